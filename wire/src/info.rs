//! The [`Op::Info`](crate::Op::Info) payload.

use crate::MAX_BATCH;
use tlpm_core::geometry::PARAM_VALUES;
use tlpm_core::{Geometry, GeometryParams};

/// Length of the [`Op::Info`](crate::Op::Info) payload: the 56 geometry values of
/// [`GeometryParams::to_values`] (the TOML contract's key order, every per-limb key as its
/// three values, lengths in mm, angles in radians, modes as ±1.0, then `l_offset` and
/// `phi_offset`, then the frames `base_in_world` and `tool` as `x, y, z, qw, qx, qy, qz`
/// each), then the fingerprint's low and high 32 bits, then [`MAX_BATCH`].
pub const INFO_LEN: usize = PARAM_VALUES + 3;

/// The [`Op::Info`](crate::Op::Info) payload of a geometry.
pub fn info_payload(g: &Geometry) -> [f64; INFO_LEN] {
    let fp = g.fingerprint();
    let mut v = [0.0; INFO_LEN];
    v[..PARAM_VALUES].copy_from_slice(&g.params().to_values());
    v[PARAM_VALUES] = (fp & 0xffff_ffff) as f64;
    v[PARAM_VALUES + 1] = (fp >> 32) as f64;
    v[PARAM_VALUES + 2] = MAX_BATCH as f64;
    v
}

/// The geometry of an [`Op::Info`](crate::Op::Info) payload, and the fingerprint it states.
pub fn geometry_from_info(v: &[f64]) -> Option<(Geometry, u64)> {
    if v.len() != INFO_LEN {
        return None;
    }
    let values: [f64; PARAM_VALUES] = v[..PARAM_VALUES].try_into().ok()?;
    let g = Geometry::new(GeometryParams::from_values(&values)).ok()?;
    let fp = (v[PARAM_VALUES] as u64) | ((v[PARAM_VALUES + 1] as u64) << 32);
    Some((g, fp))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn info_payload_round_trips_the_geometry_and_fingerprint() {
        let g = Geometry::from_toml_str(
            "L = 250\nalpha1_deg = [80, 85, 90]\nh = [590, 600, 584]\nmodes = [1, -1, 1]\nl_offset = [1, 0, -1]\nphi_offset_deg = [0, 2, 0]\n\
             [frame]\ntool = { position = [0, 0, 80], orientation = [0, 1, 0, 0] }",
        )
        .unwrap();
        let (back, fp) = geometry_from_info(&info_payload(&g)).unwrap();
        assert_eq!(back, g);
        assert_eq!(fp, g.fingerprint());
        assert!(geometry_from_info(&[0.0; 3]).is_none());
    }
}
