import Foundation

/// The model's bone projection, the same maths as `project_bones` in export/model.py and runtime_ref/model.py:
/// the elbow moves along shoulder->elbow to `Layout.upperArmPerSpan` from the shoulder, the wrist along the
/// network's elbow->wrist direction to `Layout.forearmPerSpan` from the new elbow (arm-span units).
/// Exported Core ML models already contain it; the reference model applies it here.
public enum BoneProjection: Sendable {
    public static func project(_ j: [Double]) -> [Double] {
        let s = Vec3(j[0], j[1], j[2]), e = Vec3(j[3], j[4], j[5]), w = Vec3(j[6], j[7], j[8])
        let u = e - s, f = w - e
        let eps2 = Layout.boneEps * Layout.boneEps
        let e2 = s + u * (Layout.upperArmPerSpan / (u.x * u.x + u.y * u.y + u.z * u.z + eps2).squareRoot())
        let w2 = e2 + f * (Layout.forearmPerSpan / (f.x * f.x + f.y * f.y + f.z * f.z + eps2).squareRoot())
        return [s.x, s.y, s.z, e2.x, e2.y, e2.z, w2.x, w2.y, w2.z]
    }
}
