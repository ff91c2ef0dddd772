//! Local tangent plane on the WGS-84 ellipsoid around the fleet's geodetic origin.
//!
//! `lat = lat0 + x / M`, `lon = lon0 + y / (N cos lat0)` (radians), with the meridian radius `M`
//! and prime-vertical radius `N` evaluated at the origin latitude. The companion inverts exactly
//! this formula, so the round trip is exact up to the degE7 quantisation (about 1 cm).

const WGS84_A_M: f64 = 6_378_137.0;
const WGS84_F: f64 = 1.0 / 298.257_223_563;

/// The tangent plane at one origin.
#[derive(Debug, Clone, Copy)]
pub struct TangentPlane {
    lat0_rad: f64,
    lon0_rad: f64,
    /// Meridian radius of curvature M at lat0, metres.
    m_m: f64,
    /// Prime-vertical radius N times cos(lat0), metres.
    n_cos_m: f64,
}

impl TangentPlane {
    pub fn new(lat0_deg: f64, lon0_deg: f64) -> Self {
        let lat0 = lat0_deg.to_radians();
        let e2 = WGS84_F * (2.0 - WGS84_F);
        let s2 = lat0.sin().powi(2);
        let w = 1.0 - e2 * s2;
        let n = WGS84_A_M / w.sqrt();
        let m = WGS84_A_M * (1.0 - e2) / (w * w.sqrt());
        Self {
            lat0_rad: lat0,
            lon0_rad: lon0_deg.to_radians(),
            m_m: m,
            n_cos_m: n * lat0.cos(),
        }
    }

    /// Local (x North, y East) metres to (lat, lon) degrees.
    pub fn to_geodetic(&self, x_m: f64, y_m: f64) -> (f64, f64) {
        let lat = self.lat0_rad + x_m / self.m_m;
        let lon = self.lon0_rad + y_m / self.n_cos_m;
        (lat.to_degrees(), lon.to_degrees())
    }

    /// (lat, lon) degrees back to local (x North, y East) metres.
    pub fn to_local(&self, lat_deg: f64, lon_deg: f64) -> (f64, f64) {
        let x = (lat_deg.to_radians() - self.lat0_rad) * self.m_m;
        let y = (lon_deg.to_radians() - self.lon0_rad) * self.n_cos_m;
        (x, y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let tp = TangentPlane::new(47.397742, 8.545594);
        let (lat, lon) = tp.to_geodetic(120.0, -35.5);
        let (x, y) = tp.to_local(lat, lon);
        assert!((x - 120.0).abs() < 1e-6 && (y + 35.5).abs() < 1e-6);
        // One degree of latitude is about 111 km.
        let (lat1, _) = tp.to_geodetic(111_000.0, 0.0);
        assert!((lat1 - 47.397742 - 1.0).abs() < 0.01);
    }
}
