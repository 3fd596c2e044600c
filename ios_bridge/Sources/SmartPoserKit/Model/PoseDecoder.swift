import Foundation

/// Model output (arm-span units) -> metres.
public struct PoseDecoder: PoseDecoding, Sendable {
    public let armSpan: Double
    public init(armSpan: Double) { self.armSpan = armSpan }

    public func decode(joints: [Double], distance: Double, frameIndex: Int, timestamp: Double, ready: Bool) -> Pose {
        let s = armSpan
        return Pose(frameIndex: frameIndex, timestamp: timestamp,
                    shoulder: Vec3(joints[0], joints[1], joints[2]) * s, elbow: Vec3(joints[3], joints[4], joints[5]) * s,
                    wrist: Vec3(joints[6], joints[7], joints[8]) * s, distance: distance * s, ready: ready)
    }
}
