//! Local tangent plane on the WGS-84 ellipsoid around the fleet's geodetic origin: the one
//! definition shared with the companion (`wingman_common::geo`), so the round trip between the
//! simulator's positions and the companion's reading of them is exact up to the degE7
//! quantisation (about 1 cm).

pub use wingman_common::geo::TangentPlane;
