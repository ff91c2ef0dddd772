//! The local tangent plane on WGS-84 that the companion and the simulator share: x North,
//! y East, metres, around a geodetic origin; `x = (lat - lat0) M`, `y = (lon - lon0) N cos(lat0)`
//! (radians) with the meridian radius M and prime-vertical radius N at the origin latitude, the
//! longitude difference wrapped into (-180, 180] degrees. One definition, so the simulator's
//! positions and the companion's reading of them cannot drift apart.

use crate::angle::wrap_pi;

/// WGS-84 semi-major axis, m.
pub const WGS84_A_M: f64 = 6_378_137.0;
/// WGS-84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;

/// WGS-84 first eccentricity squared.
pub fn wgs84_e2() -> f64 {
    WGS84_F * (2.0 - WGS84_F)
}

/// Meridian radius of curvature M at a latitude (rad), m.
pub fn meridian_radius_m(lat_rad: f64) -> f64 {
    let e2 = wgs84_e2();
    let s = lat_rad.sin();
    WGS84_A_M * (1.0 - e2) / (1.0 - e2 * s * s).powf(1.5)
}

/// Prime-vertical radius of curvature N at a latitude (rad), m.
pub fn prime_vertical_radius_m(lat_rad: f64) -> f64 {
    let e2 = wgs84_e2();
    let s = lat_rad.sin();
    WGS84_A_M / (1.0 - e2 * s * s).sqrt()
}

/// A local tangent plane around a geodetic origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TangentPlane {
    lat0_rad: f64,
    lon0_rad: f64,
    /// Meridian radius at the origin, m.
    m_m: f64,
    /// `N cos(lat0)`, m.
    n_cos_m: f64,
}

impl TangentPlane {
    /// The plane around `(lat0_deg, lon0_deg)`. The caller validates the range.
    pub fn new(lat0_deg: f64, lon0_deg: f64) -> Self {
        let lat0 = lat0_deg.to_radians();
        Self {
            lat0_rad: lat0,
            lon0_rad: lon0_deg.to_radians(),
            m_m: meridian_radius_m(lat0),
            n_cos_m: prime_vertical_radius_m(lat0) * lat0.cos(),
        }
    }

    /// Origin latitude and longitude, degrees.
    pub fn origin_deg(&self) -> (f64, f64) {
        (self.lat0_rad.to_degrees(), self.lon0_rad.to_degrees())
    }

    /// Geodetic (degrees) to local `(x_north_m, y_east_m)`.
    pub fn to_local(&self, lat_deg: f64, lon_deg: f64) -> (f64, f64) {
        let dlat = lat_deg.to_radians() - self.lat0_rad;
        let dlon = wrap_pi(lon_deg.to_radians() - self.lon0_rad);
        (dlat * self.m_m, dlon * self.n_cos_m)
    }

    /// Local `(x_north_m, y_east_m)` to geodetic `(lat_deg, lon_deg)`, the inverse of
    /// [`TangentPlane::to_local`].
    pub fn to_geodetic(&self, x_north_m: f64, y_east_m: f64) -> (f64, f64) {
        let lat = self.lat0_rad + x_north_m / self.m_m;
        let lon = wrap_pi(self.lon0_rad + y_east_m / self.n_cos_m);
        (lat.to_degrees(), lon.to_degrees())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_the_antimeridian() {
        let tp = TangentPlane::new(47.397742, 8.545594);
        let (lat, lon) = tp.to_geodetic(120.0, -35.5);
        let (x, y) = tp.to_local(lat, lon);
        assert!((x - 120.0).abs() < 1e-6 && (y + 35.5).abs() < 1e-6);
        let (lat1, _) = tp.to_geodetic(111_000.0, 0.0);
        assert!((lat1 - 47.397742 - 1.0).abs() < 0.01);
        // Across 180 degrees the plane stays continuous.
        let tp = TangentPlane::new(0.0, 179.9999);
        let (_, lon) = tp.to_geodetic(0.0, 50.0);
        assert!(lon < -179.0, "{lon}");
        let (_, y) = tp.to_local(0.0, lon);
        assert!((y - 50.0).abs() < 1e-6, "{y}");
    }
}
