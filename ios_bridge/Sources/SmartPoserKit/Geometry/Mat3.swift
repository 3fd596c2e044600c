import Foundation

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
