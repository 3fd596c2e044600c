/// Where raw samples go: `SmartPoserSession` conforms, so sources (Core Motion, Nearby Interaction, the
/// watch link) can feed it, or a test double. Each sample is tagged with its calibration phase and is
/// either accepted or dropped and counted: a bad sample never throws.
public protocol SampleSink: AnyObject {
    /// A phone sample; returns the poses it completed.
    func push(phone: PhoneSample, phase: LivePhase) -> [Pose]
    /// A watch sample (late samples are expected); returns the poses it completed.
    func push(watch: WatchSample, phase: LivePhase) -> [Pose]
    /// A UWB reading; returns the poses it completed.
    func push(uwb: UWBSample, phase: LivePhase) -> [Pose]
}
