import Foundation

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
