/// One tagged sample as the live wire format (live/wire.py, `LiveForwarder`) and the conformance fixture
/// spell it: kind and phase as strings, the values as sent. For recordings and other untyped sources;
/// `SmartPoserSession.push(_:)` checks it like runtime_ref's `push(kind, t, q, a, d, phase)`: an unknown
/// kind or phase is dropped and counted, a missing or malformed `q` / `a` counts as a bad quaternion /
/// acceleration.
public struct SampleEvent: Equatable, Codable, Sendable {
    /// "phone", "watch" or "uwb" (`SampleKind`).
    public var kind: String
    /// Seconds, on the clock shared by all three streams.
    public var t: Double
    /// Attitude quaternion x, y, z, w (phone and watch).
    public var q: [Double]?
    /// User acceleration x, y, z in g, device frame (phone and watch).
    public var a: [Double]?
    /// UWB distance in metres; nil: no reading.
    public var d: Double?
    /// "still", "tpose", "live" or "idle" (`LivePhase`).
    public var phase: String

    enum CodingKeys: String, CodingKey { case kind = "type", t, q, a, d, phase }

    public init(kind: String, t: Double, q: [Double]? = nil, a: [Double]? = nil, d: Double? = nil, phase: String = LivePhase.live.rawValue) {
        self.kind = kind
        self.t = t
        self.q = q
        self.a = a
        self.d = d
        self.phase = phase
    }

    public init(from decoder: Decoder) throws {
        let c = try decoder.container(keyedBy: CodingKeys.self)
        kind = try c.decode(String.self, forKey: .kind)
        t = try c.decode(Double.self, forKey: .t)
        q = try c.decodeIfPresent([Double].self, forKey: .q)
        a = try c.decodeIfPresent([Double].self, forKey: .a)
        d = try c.decodeIfPresent(Double.self, forKey: .d)
        phase = try c.decodeIfPresent(String.self, forKey: .phase) ?? LivePhase.live.rawValue
    }
}
