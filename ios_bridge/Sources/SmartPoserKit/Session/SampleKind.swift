/// The three sample streams (`rawValue`: the wire's and runtime_ref's `kind`).
public enum SampleKind: String, CaseIterable, Codable, Sendable {
    case phone, watch, uwb
}
