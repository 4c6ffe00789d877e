//! Rotation matrix to quaternion exactly as `scipy.spatial.transform.Rotation.from_matrix(m)
//! .as_quat()` computes it (Shepperd's method, scalar last), which is how Meta-World observes
//! object orientations: the sign convention matters for observation parity.

/// The (x, y, z, w) quaternion of a row-major 3x3 rotation matrix.
pub fn matrix_to_quat(m: &[f64; 9]) -> [f64; 4] {
    let at = |r: usize, c: usize| m[3 * r + c];
    let trace = at(0, 0) + at(1, 1) + at(2, 2);
    let decision = [at(0, 0), at(1, 1), at(2, 2), trace];
    // argmax picks the first maximum, as numpy does.
    let mut choice = 0;
    for (i, d) in decision.iter().enumerate() {
        if *d > decision[choice] {
            choice = i;
        }
    }
    let mut q = [0.0; 4];
    if choice != 3 {
        let (i, j, k) = (choice, (choice + 1) % 3, (choice + 2) % 3);
        q[i] = 1.0 - trace + 2.0 * at(i, i);
        q[j] = at(j, i) + at(i, j);
        q[k] = at(k, i) + at(i, k);
        q[3] = at(k, j) - at(j, k);
    } else {
        q[0] = at(2, 1) - at(1, 2);
        q[1] = at(0, 2) - at(2, 0);
        q[2] = at(1, 0) - at(0, 1);
        q[3] = 1.0 + trace;
    }
    let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    q.map(|x| x / norm)
}

#[cfg(test)]
mod tests {
    use super::matrix_to_quat;

    #[test]
    fn identity_and_half_turns() {
        let eye = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        assert_eq!(matrix_to_quat(&eye), [0.0, 0.0, 0.0, 1.0]);
        // 180° about z: diag(-1, -1, 1); scipy gives (0, 0, 1, 0).
        let half_z = [-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0];
        assert_eq!(matrix_to_quat(&half_z), [0.0, 0.0, 1.0, 0.0]);
        // 90° about x: scipy gives (sin 45°, 0, 0, cos 45°).
        let quarter_x = [1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0];
        let q = matrix_to_quat(&quarter_x);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((q[0] - h).abs() < 1e-12 && q[1].abs() < 1e-12 && (q[3] - h).abs() < 1e-12);
    }
}
