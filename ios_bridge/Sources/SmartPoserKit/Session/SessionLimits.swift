/// The bounds of `SmartPoserSession`, the constants of runtime_ref/live_session.py (the conformance fixture
/// carries them and ConformanceFixtureTests compares): what a sample's values may be, and how much the
/// session keeps while it waits for calibration. The quaternion rule is `Layout.quaternionNormTolerance`.
public enum SessionLimits: Sendable {
    /// A component of user acceleration beyond this (g) is not a measurement (a watch's accelerometer range).
    public static let maxAccelerationG = 16.0
    /// A UWB distance beyond this (metres) is not a distance (Nearby Interaction's useful range is ~9 m).
    public static let maxDistance = 20.0
    /// A timestamp beyond +-this (seconds) is not one.
    public static let maxAbsTimestamp = 1e12
    /// Still and T-pose samples kept per device and phase (the latest): 60 s at 25 Hz.
    public static let maxPhaseSamples = 1500
    /// Live samples waiting for calibration (~7 s of all three streams).
    public static let maxWaiting = 500
    /// How far (seconds) a live timestamp may lead every stream's latest before it needs a second stream's confirmation.
    public static let maxLead = 5.0
    /// A silence between frames longer than this (seconds) restarts the model's warm-up (runtime_ref
    /// `StreamingPoser.MAX_GAP_S`): the window no longer describes recent motion.
    public static let maxGap = 0.5
}
