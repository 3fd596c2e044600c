/// The bounds of the package's async streams: how much each holds when its consumer is slow. Past them the
/// newest elements are kept and the dropped ones counted (`SmartPoserTracker.droppedPoses`, the sources'
/// `droppedSamples`), so a stalled consumer costs memory up to these bounds only, never more.
public enum StreamLimits: Sendable {
    /// Poses a `SmartPoserTracker.poses` stream holds for its consumer: 10 s at 25 Hz.
    public static let poseBuffer = 250
    /// Samples a source's `samples` stream holds (`MotionSource`, `UWBSource`, `WatchLinkReceiver`): 10 s of
    /// a 25 Hz device.
    public static let sampleBuffer = 250
}
