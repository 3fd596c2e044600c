import Foundation

/// A 3-vector.
public struct Vec3: Equatable, Codable, Sendable {
    public var x: Double, y: Double, z: Double
    public init(_ x: Double, _ y: Double, _ z: Double) { self.x = x; self.y = y; self.z = z }
    public static let zero = Vec3(0, 0, 0)
    public var array: [Double] { [x, y, z] }
    public var isFinite: Bool { x.isFinite && y.isFinite && z.isFinite }
    public var norm: Double { (x * x + y * y + z * z).squareRoot() }
    public static func + (a: Vec3, b: Vec3) -> Vec3 { Vec3(a.x + b.x, a.y + b.y, a.z + b.z) }
    public static func - (a: Vec3, b: Vec3) -> Vec3 { Vec3(a.x - b.x, a.y - b.y, a.z - b.z) }
    public static func * (a: Vec3, s: Double) -> Vec3 { Vec3(a.x * s, a.y * s, a.z * s) }
    public func cross(_ b: Vec3) -> Vec3 { Vec3(y * b.z - z * b.y, z * b.x - x * b.z, x * b.y - y * b.x) }
}

/// A 3x3 matrix, row-major (entry (r, c) at 3r + c), as the feature layout flattens rotations.
public struct Mat3: Equatable, Codable, Sendable {
    public var m: [Double]
    public init(_ m: [Double]) { precondition(m.count == 9); self.m = m }
    public init(columns a: Vec3, _ b: Vec3, _ c: Vec3) { m = [a.x, b.x, c.x, a.y, b.y, c.y, a.z, b.z, c.z] }
    public static let identity = Mat3([1, 0, 0, 0, 1, 0, 0, 0, 1])
    public subscript(r: Int, c: Int) -> Double { m[3 * r + c] }
    public var transpose: Mat3 { Mat3([m[0], m[3], m[6], m[1], m[4], m[7], m[2], m[5], m[8]]) }
    public var column0: Vec3 { Vec3(m[0], m[3], m[6]) }
    public var determinant: Double {
        m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6]) + m[2] * (m[3] * m[7] - m[4] * m[6])
    }
    public static func * (a: Mat3, b: Mat3) -> Mat3 {
        var out = [Double](repeating: 0, count: 9)
        for r in 0..<3 { for c in 0..<3 {
            out[3 * r + c] = a.m[3 * r] * b.m[c] + a.m[3 * r + 1] * b.m[3 + c] + a.m[3 * r + 2] * b.m[6 + c]
        } }
        return Mat3(out)
    }
    public static func * (a: Mat3, v: Vec3) -> Vec3 {
        Vec3(a.m[0] * v.x + a.m[1] * v.y + a.m[2] * v.z, a.m[3] * v.x + a.m[4] * v.y + a.m[5] * v.z,
             a.m[6] * v.x + a.m[7] * v.y + a.m[8] * v.z)
    }
    var inverse: Mat3 {
        let d = determinant
        let a = m
        return Mat3([
            (a[4] * a[8] - a[5] * a[7]) / d, (a[2] * a[7] - a[1] * a[8]) / d, (a[1] * a[5] - a[2] * a[4]) / d,
            (a[5] * a[6] - a[3] * a[8]) / d, (a[0] * a[8] - a[2] * a[6]) / d, (a[2] * a[3] - a[0] * a[5]) / d,
            (a[3] * a[7] - a[4] * a[6]) / d, (a[1] * a[6] - a[0] * a[7]) / d, (a[0] * a[4] - a[1] * a[3]) / d,
        ])
    }
    /// max |R^T R - I| entry and |det R - 1|: zero for a rotation.
    public var rotationDefect: Double {
        let p = transpose * self
        var worst = abs(determinant - 1)
        for r in 0..<3 { for c in 0..<3 { worst = max(worst, abs(p[r, c] - (r == c ? 1 : 0))) } }
        return worst
    }
}

/// A Core Motion attitude quaternion (CMQuaternion order: x, y, z, w; scalar last).
public struct Quaternion: Equatable, Codable, Sendable {
    public var x: Double, y: Double, z: Double, w: Double
    public init(x: Double, y: Double, z: Double, w: Double) { self.x = x; self.y = y; self.z = z; self.w = w }
    public var norm: Double { (x * x + y * y + z * z + w * w).squareRoot() }

    /// Checked and normalised, or an error naming the field (a zero, non-finite or far-from-unit quaternion).
    public func validated(field: String, index: Int?) throws -> Quaternion {
        guard x.isFinite, y.isFinite, z.isFinite, w.isFinite else {
            throw SmartPoserError.invalidSample(field: field, index: index, reason: "contains NaN or inf")
        }
        let n = norm
        guard abs(n - 1) <= Layout.quaternionNormTolerance else {
            throw SmartPoserError.invalidSample(field: field, index: index, reason: "not a unit quaternion (norm \(n))")
        }
        return Quaternion(x: x / n, y: y / n, z: z / n, w: w / n)
    }

    /// The rotation matrix (device -> reference frame), the same formula as runtime_ref.rotations.quat_to_matrix.
    public var matrix: Mat3 {
        Mat3([
            1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
        ])
    }
}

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
