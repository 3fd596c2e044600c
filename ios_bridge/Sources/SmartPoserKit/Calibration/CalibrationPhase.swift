/// The calibration phase a failed calibration names (runtime_ref `CalibrationError.phase`): the one the user
/// must repeat. Its `rawValue` is the phase's `LivePhase` spelling.
public enum CalibrationPhase: String, CaseIterable, Codable, Sendable {
    /// Phone and watch side by side, still.
    case still
    /// Arm out sideways, palm down.
    case tpose

    /// How messages name the phase ("side-by-side", "T-pose").
    public var displayName: String {
        switch self {
        case .still: return "side-by-side"
        case .tpose: return "T-pose"
        }
    }

    /// The sample tag of this phase.
    public var livePhase: LivePhase {
        switch self {
        case .still: return .still
        case .tpose: return .tpose
        }
    }
}
