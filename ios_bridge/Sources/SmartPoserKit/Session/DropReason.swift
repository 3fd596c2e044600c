/// Why `SmartPoserSession` dropped a sample: the reasons (and spellings, `rawValue`) of runtime_ref's
/// `SmartPoserSession` (`SessionStats.dropped`), so the twins' counters compare one to one.
public enum DropReason: String, CaseIterable, Codable, Sendable {
    /// A `SampleEvent` whose kind is not phone, watch or uwb.
    case unknownKind = "unknown_kind"
    /// A `SampleEvent` whose phase is not still, tpose, live or idle.
    case unknownPhase = "unknown_phase"
    /// Not finite, or beyond `SessionLimits.maxAbsTimestamp`.
    case badTimestamp = "bad_timestamp"
    /// A UWB distance that is NaN, infinite, negative or beyond `SessionLimits.maxDistance` (nil is no reading).
    case badDistance = "bad_distance"
    /// Not finite, or a norm more than `Layout.quaternionNormTolerance` from 1.
    case badQuaternion = "bad_quaternion"
    /// Not finite, or a component beyond `SessionLimits.maxAccelerationG`.
    case badAcceleration = "bad_acceleration"
    /// A live timestamp more than `SessionLimits.maxLead` ahead of every stream, not confirmed by another stream.
    case futureTimestamp = "future_timestamp"
    /// The oldest live sample waiting for calibration, pushed out by a newer one (`SessionLimits.maxWaiting`).
    case waitingOverflow = "waiting_overflow"
    /// A live sample that waited for a calibration which then failed.
    case calibrationFailed = "calibration_failed"
    /// A sample the frame assembler refused (a phone timestamp not after the previous one, a repeated
    /// watch or UWB timestamp).
    case refused
}
