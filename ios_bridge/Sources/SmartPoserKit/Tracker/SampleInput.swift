/// One input of a `SmartPoserTracker`: a typed sample, which the tracker tags with its current calibration
/// phase (`SmartPoserTracker.phase`) when it takes it, or an untyped `SampleEvent` (a recording, the live wire
/// format), which carries its own phase and is checked like `SmartPoserSession.push(_:)` checks it.
public enum SampleInput: Equatable, Sendable {
    case phone(PhoneSample)
    case watch(WatchSample)
    case uwb(UWBSample)
    case event(SampleEvent)
}
