import Foundation

/// The chordal L2 mean of rotations: the orthogonal polar factor of their arithmetic mean, by Newton's
/// iteration X <- (X + X^-T) / 2 (it converges to U V^T of the SVD, the same rotation that
/// runtime_ref.rotations.mean_rotation computes with numpy's SVD).
public func meanRotation(_ rotations: [Mat3]) -> Mat3 {
    var sum = [Double](repeating: 0, count: 9)
    for r in rotations { for k in 0..<9 { sum[k] += r.m[k] } }
    var x = Mat3(sum.map { $0 / Double(rotations.count) })
    for _ in 0..<100 {
        let next = Mat3(zip(x.m, x.inverse.transpose.m).map { ($0 + $1) / 2 })
        let change = zip(next.m, x.m).map { abs($0 - $1) }.max() ?? 0
        x = next
        if change < 1e-15 { break }
    }
    return x
}
