/// The decoding stage: model output (arm-span units) -> a `Pose` in metres. `PoseDecoder` is the implementation.
public protocol PoseDecoding {
    /// One pose from the model's 9 joint values and corrected distance (arm-span units).
    func decode(joints: [Double], distance: Double, frameIndex: Int, timestamp: Double, ready: Bool) -> Pose
}
