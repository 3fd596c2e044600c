import Foundation

/// The 25-feature frame of docs/frame_layout.md, identical to runtime_ref.features:
/// [d / span, R_p (row-major), R_p^T R_w (row-major), a_p / 30, R_p^T (a_w - a_p) / 30].
public struct FeatureEncoder: FeatureEncoding, Sendable {
    public let armSpan: Double

    public init(armSpan: Double) throws {
        guard armSpan.isFinite, Layout.armSpanRange.contains(armSpan) else {
            throw SmartPoserError.invalidSample(field: "arm_span", index: nil,
                                                reason: "\(armSpan) m is outside the plausible range \(Layout.armSpanRange)")
        }
        self.armSpan = armSpan
    }

    public func encode(phoneRot: Mat3, watchRot: Mat3, phoneAcc: Vec3, watchAcc: Vec3, distance: Double,
                       index: Int? = nil) throws -> [Double] {
        for (name, r) in [("phone_rot", phoneRot), ("watch_rot", watchRot)] {
            guard r.m.allSatisfy({ $0.isFinite }) else { throw SmartPoserError.invalidSample(field: name, index: index, reason: "contains NaN or inf") }
            guard r.rotationDefect <= Layout.rotationTolerance else {
                throw SmartPoserError.invalidSample(field: name, index: index, reason: "not a rotation matrix (defect \(r.rotationDefect))")
            }
        }
        _ = try checkedVector(phoneAcc, field: "phone_acc", index: index)
        _ = try checkedVector(watchAcc, field: "watch_acc", index: index)
        guard distance.isFinite else { throw SmartPoserError.invalidSample(field: "distance", index: index, reason: "contains NaN or inf") }
        guard distance >= 0 else { throw SmartPoserError.invalidSample(field: "distance", index: index, reason: "negative distance") }
        let pT = phoneRot.transpose
        var f = [Double](repeating: 0, count: Layout.nFeatures)
        f[0] = distance / armSpan
        f.replaceSubrange(Layout.phoneRot, with: phoneRot.m)
        f.replaceSubrange(Layout.watchRelRot, with: (pT * watchRot).m)
        f.replaceSubrange(Layout.phoneAcc, with: (phoneAcc * Layout.accScale).array)
        f.replaceSubrange(Layout.watchRelAcc, with: ((pT * (watchAcc - phoneAcc)) * Layout.accScale).array)
        if let j = f.firstIndex(where: { abs($0) > Layout.maxFeatureAbs }) {
            throw SmartPoserError.invalidSample(field: Layout.featureNames[j], index: index,
                                                reason: "\(f[j]) is beyond the plausible magnitude \(Layout.maxFeatureAbs)")
        }
        return f
    }
}
