import Foundation

/// Model output (arm-span units) -> metres, each arm segment at the wearer's bone length.
///
/// The model's output is on the arm span's proportional bone lengths (`BoneProjection`); a wearer's measured
/// `upperArm` / `forearm` (metres) rescale each segment exactly, keeping its direction (runtime_ref/bones.py).
public struct PoseDecoder: PoseDecoding, Sendable {
    public let armSpan: Double
    public let upperArm: Double
    public let forearm: Double

    /// - Parameters: upperArm / forearm: measured lengths in metres (default: the arm span's proportions).
    public init(armSpan: Double, upperArm: Double? = nil, forearm: Double? = nil) throws {
        for (name, v) in [("upperArm", upperArm), ("forearm", forearm)] {
            if let v, !(v.isFinite && Layout.boneLengthRange.contains(v)) {
                let r = Layout.boneLengthRange
                throw SmartPoserError.invalidSample(field: name, index: nil, reason: "\(v) m is outside \(r.lowerBound)-\(r.upperBound) m")
            }
        }
        self.armSpan = armSpan
        self.upperArm = upperArm ?? Layout.upperArmPerSpan * armSpan
        self.forearm = forearm ?? Layout.forearmPerSpan * armSpan
    }

    public func decode(joints: [Double], distance: Double, frameIndex: Int, timestamp: Double, ready: Bool) -> Pose {
        let sh = Vec3(joints[0], joints[1], joints[2]), el = Vec3(joints[3], joints[4], joints[5]), wr = Vec3(joints[6], joints[7], joints[8])
        let shoulder = sh * armSpan
        let elbow = shoulder + (el - sh) * (upperArm / Layout.upperArmPerSpan)
        let wrist = elbow + (wr - el) * (forearm / Layout.forearmPerSpan)
        return Pose(frameIndex: frameIndex, timestamp: timestamp, shoulder: shoulder, elbow: elbow, wrist: wrist,
                    distance: distance * armSpan, ready: ready)
    }
}
