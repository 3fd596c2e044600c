import Foundation

/// Forwards samples to a laptop running `smartposer serve` (live/wire.py), in its wire format:
/// UTF-8 JSON lines, one object per line, at most `maxLineBytes` bytes, first a hello:
///
/// ```
/// {"type":"hello","arm_span":1.72,"token":"..."}     token: printed by `smartposer serve`
/// {"type":"phone","t":12.345,"q":[x,y,z,w],"a":[x,y,z],"phase":"live"}
/// {"type":"watch","t":12.351,"q":[x,y,z,w],"a":[x,y,z],"phase":"live"}
/// {"type":"uwb","t":12.3,"d":0.62,"phase":"live"}          d: metres or null
/// ```
/// `t` seconds on one clock, `q` the Core Motion attitude quaternion (x, y, z, w), `a` user acceleration in
/// g (device frame, as Core Motion reports it: the receiver converts). The transport is the app's:
/// `write` gets each line (with its newline), e.g. for an `NWConnection` to port 9000.
public final class LiveForwarder {
    /// The receiver's `MAX_LINE`.
    public static let maxLineBytes = 4096
    public let armSpan: Double
    /// The receiver's token (`smartposer serve` prints it); the receiver refuses a session without it.
    public let token: String
    private let write: (Data) -> Void
    private var helloSent = false

    public init(armSpan: Double, token: String = "", write: @escaping (Data) -> Void) throws {
        guard armSpan.isFinite, Layout.armSpanRange.contains(armSpan) else {
            throw SmartPoserError.invalidSample(field: "arm_span", index: nil, reason: "\(armSpan) m is outside the plausible range \(Layout.armSpanRange)")
        }
        self.armSpan = armSpan
        self.token = token
        self.write = write
    }

    /// Send the hello line (done automatically before the first sample).
    public func hello() {
        guard !helloSent else { return }
        helloSent = true
        emit("{\"type\":\"hello\",\"arm_span\":\(Self.number(armSpan)),\"token\":\(Self.jsonString(token))}")
    }

    /// A JSON string literal (quotes, backslashes and control characters escaped).
    static func jsonString(_ s: String) -> String {
        var out = "\""
        for u in s.unicodeScalars {
            switch u {
            case "\"": out += "\\\""
            case "\\": out += "\\\\"
            case _ where u.value < 0x20: out += String(format: "\\u%04x", u.value)
            default: out.unicodeScalars.append(u)
            }
        }
        return out + "\""
    }

    public func forward(phone: PhoneSample, phase: LivePhase = .live) throws { try forward(device: "phone", phone, phase) }
    public func forward(watch: WatchSample, phase: LivePhase = .live) throws { try forward(device: "watch", watch, phase) }

    public func forward(uwb: UWBSample, phase: LivePhase = .live) throws {
        let d: String
        if let v = uwb.distance, !v.isNaN {
            guard v.isFinite else { throw SmartPoserError.invalidSample(field: "uwb.distance", index: nil, reason: "not finite") }
            d = Self.number(v)
        } else {
            d = "null"
        }
        hello()
        emit("{\"type\":\"uwb\",\"t\":\(try Self.finite(uwb.timestamp, "uwb.t")),\"d\":\(d),\"phase\":\"\(phase.rawValue)\"}")
    }

    private func forward(device: String, _ s: DeviceSample, _ phase: LivePhase) throws {
        let q = [s.attitude.x, s.attitude.y, s.attitude.z, s.attitude.w]
        let a = [s.userAccelerationG.x, s.userAccelerationG.y, s.userAccelerationG.z]
        let t = try Self.finite(s.timestamp, "\(device).t")
        let qs = try q.map { try Self.finite($0, "\(device).q") }.joined(separator: ",")
        let as_ = try a.map { try Self.finite($0, "\(device).a") }.joined(separator: ",")
        hello()
        emit("{\"type\":\"\(device)\",\"t\":\(t),\"q\":[\(qs)],\"a\":[\(as_)],\"phase\":\"\(phase.rawValue)\"}")
    }

    private func emit(_ line: String) { write(Data((line + "\n").utf8)) }

    /// JSON for a finite Double (Swift's shortest round-trip form, valid JSON).
    static func number(_ v: Double) -> String { "\(v)" }

    static func finite(_ v: Double, _ field: String) throws -> String {
        guard v.isFinite else { throw SmartPoserError.invalidSample(field: field, index: nil, reason: "not finite (JSON has no NaN)") }
        return number(v)
    }
}
