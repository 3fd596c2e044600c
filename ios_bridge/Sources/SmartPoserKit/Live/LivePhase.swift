/// The `phase` of a live sample line (`smartposer serve`'s receiver collects still and T-pose samples,
/// calibrates at the first live sample, and ignores idle ones).
public enum LivePhase: String, Sendable, CaseIterable {
    /// Phone and watch lie still side by side.
    case still
    /// Arms out, palms down.
    case tpose
    /// Normal use: poses are computed.
    case live
    /// Ignored (e.g. while putting the devices on).
    case idle
}
