import Foundation

/// A pose: shoulder, elbow, wrist in metres in the shoulder-origin body frame, for one frame.
public struct Pose: Equatable, Sendable {
    public var frameIndex: Int
    public var timestamp: Double
    public var shoulder: Vec3
    public var elbow: Vec3
    public var wrist: Vec3
    /// Corrected phone-watch distance, metres.
    public var distance: Double
    /// False while the window still holds warm-up copies of the first frame.
    public var ready: Bool

    /// A pose from its parts (metres): what `PoseDecoding` makes, and what an app's own tests or recordings build.
    public init(frameIndex: Int, timestamp: Double, shoulder: Vec3, elbow: Vec3, wrist: Vec3, distance: Double, ready: Bool) {
        self.frameIndex = frameIndex
        self.timestamp = timestamp
        self.shoulder = shoulder
        self.elbow = elbow
        self.wrist = wrist
        self.distance = distance
        self.ready = ready
    }
}
