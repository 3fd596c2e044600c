/// Where raw samples go: `SmartPoserSession` conforms, so sources (Core Motion, Nearby Interaction, the
/// watch link) can feed it, or a test double.
public protocol SampleSink: AnyObject {
    /// Feed a phone sample; returns the poses it completed.
    func feed(phone: PhoneSample) throws -> [Pose]
    /// Feed a watch sample (late samples are expected); returns the poses it completed.
    func feed(watch: WatchSample) throws -> [Pose]
    /// Feed a UWB reading; returns the poses it completed.
    func feed(uwb: UWBSample) throws -> [Pose]
}
