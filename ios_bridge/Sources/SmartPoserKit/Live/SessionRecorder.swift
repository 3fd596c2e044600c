import Foundation

/// The session-log format of runtime_ref/session_log.py (docs/collect.md): UTF-8 JSON lines, a header, every
/// sample as the live wire message plus `rx` (when the recorder received it), then an `end` line.
///
/// ```
/// {"format":"smartposer-session","version":1,"arm_span":1.72,"start_time":"2025-01-31T10:22:03Z","recorder":"SmartPoserKit"}
/// {"type":"phone","t":12.345,"q":[x,y,z,w],"a":[x,y,z],"phase":"live","rx":12.351}
/// {"type":"uwb","t":12.3,"d":0.62,"phase":"live","rx":12.31}
/// {"type":"end","samples":2,"over_limit":0}
/// ```
public enum SessionLogFormat: Sendable {
    public static let format = "smartposer-session"
    public static let version = 1
    /// runtime_ref's `MAX_LOG_BYTES`: about 8 hours of the three streams.
    public static let maxLogBytes = 256 << 20
    /// runtime_ref's `MAX_LINE_BYTES`.
    public static let maxLineBytes = 4096
    static let endReserve = 256
}

/// Records a session on the phone, without a laptop: every sample to a new file (never an existing one) in
/// `directory` (default: the app's documents), in the session-log format that `smartposer import` reads.
///
/// `rx` is `clock()` when the sample is recorded: by default the phone's uptime, the clock of Core Motion's
/// timestamps. Each line is written as it comes (a crash leaves every sample before it; the file then has no
/// end line and `smartposer import --partial` takes it). Beyond `maxBytes` samples are counted in
/// `overLimit`, not written. Not thread-safe: record from one queue.
public final class SessionRecorder {
    public let url: URL
    public let maxBytes: Int
    public private(set) var samples = 0
    public private(set) var overLimit = 0
    public private(set) var isFinished = false
    private let handle: FileHandle
    private let clock: () -> Double
    private var size = 0

    /// The app's documents folder (where the Files app and AirDrop see the logs).
    public static func documentsDirectory() throws -> URL {
        guard let url = FileManager.default.urls(for: .documentDirectory, in: .userDomainMask).first else {
            throw SmartPoserError.platformUnavailable("no documents directory")
        }
        return url
    }

    public init(armSpan: Double, directory: URL? = nil, wearer: String = "", startDate: Date = Date(),
                maxBytes: Int = SessionLogFormat.maxLogBytes, clock: @escaping () -> Double = { ProcessInfo.processInfo.systemUptime }) throws {
        guard armSpan.isFinite, Layout.armSpanRange.contains(armSpan) else {
            throw SmartPoserError.invalidSample(field: "arm_span", index: nil, reason: "\(armSpan) m is outside the plausible range \(Layout.armSpanRange)")
        }
        guard wearer.count <= 64 else { throw SmartPoserError.invalidSample(field: "wearer", index: nil, reason: "at most 64 characters") }
        let folder = try directory ?? Self.documentsDirectory()
        try FileManager.default.createDirectory(at: folder, withIntermediateDirectories: true)
        let stamp = Self.formatter("yyyyMMdd'T'HHmmss'Z'").string(from: startDate)
        var header = "{\"format\":\"\(SessionLogFormat.format)\",\"version\":\(SessionLogFormat.version),\"arm_span\":\(LiveForwarder.number(armSpan))"
        header += ",\"start_time\":\"\(Self.formatter("yyyy-MM-dd'T'HH:mm:ss'Z'").string(from: startDate))\""
        if !wearer.isEmpty { header += ",\"wearer\":\(LiveForwarder.jsonString(wearer))" }
        header += ",\"recorder\":\"SmartPoserKit\"}\n"
        let data = Data(header.utf8)
        var made: URL?
        for n in 1..<1000 {
            let candidate = folder.appendingPathComponent("session-\(stamp)-\(n).jsonl")
            if FileManager.default.fileExists(atPath: candidate.path) { continue }
            do {
                try data.write(to: candidate, options: .withoutOverwriting)  // O_EXCL: never an existing file
                made = candidate
                break
            } catch {
                if FileManager.default.fileExists(atPath: candidate.path) { continue }
                throw error
            }
        }
        guard let url = made else { throw SmartPoserError.invalidSample(field: "directory", index: nil, reason: "999 session logs in one second") }
        self.url = url
        self.handle = try FileHandle(forWritingTo: url)
        handle.seekToEndOfFile()
        self.size = data.count
        self.maxBytes = maxBytes
        self.clock = clock
    }

    deinit { finish() }

    static func formatter(_ format: String) -> DateFormatter {
        let f = DateFormatter()
        f.locale = Locale(identifier: "en_US_POSIX")
        f.timeZone = TimeZone(identifier: "UTC")
        f.dateFormat = format
        return f
    }

    public func record(phone: PhoneSample, phase: LivePhase = .live) throws { try record(device: "phone", phone, phase) }
    public func record(watch: WatchSample, phase: LivePhase = .live) throws { try record(device: "watch", watch, phase) }

    public func record(uwb: UWBSample, phase: LivePhase = .live) throws {
        var d = "null"
        if let v = uwb.distance, !v.isNaN { d = try LiveForwarder.finite(v, "uwb.distance") }
        let t = try LiveForwarder.finite(uwb.timestamp, "uwb.t")
        emit("{\"type\":\"uwb\",\"t\":\(t),\"d\":\(d),\"phase\":\"\(phase.rawValue)\",\"rx\":\(LiveForwarder.number(clock()))}")
    }

    private func record(device: String, _ s: DeviceSample, _ phase: LivePhase) throws {
        let t = try LiveForwarder.finite(s.timestamp, "\(device).t")
        let q = try [s.attitude.x, s.attitude.y, s.attitude.z, s.attitude.w].map { try LiveForwarder.finite($0, "\(device).q") }
        let a = try [s.userAccelerationG.x, s.userAccelerationG.y, s.userAccelerationG.z].map { try LiveForwarder.finite($0, "\(device).a") }
        emit("{\"type\":\"\(device)\",\"t\":\(t),\"q\":[\(q.joined(separator: ","))],\"a\":[\(a.joined(separator: ","))]"
             + ",\"phase\":\"\(phase.rawValue)\",\"rx\":\(LiveForwarder.number(clock()))}")
    }

    private func emit(_ line: String) {
        guard !isFinished else { return }
        let data = Data((line + "\n").utf8)
        guard data.count <= SessionLogFormat.maxLineBytes, size + data.count <= maxBytes - SessionLogFormat.endReserve else {
            overLimit += 1
            return
        }
        handle.write(data)
        size += data.count
        samples += 1
    }

    /// Writes the end line and closes the file (again: nothing).
    public func finish() {
        guard !isFinished else { return }
        isFinished = true
        handle.write(Data("{\"type\":\"end\",\"samples\":\(samples),\"over_limit\":\(overLimit)}\n".utf8))
        handle.closeFile()
    }
}

/// A session log read back (``SessionLogReader``): the samples of each stream in file order with their phase
/// and arrival time, bad lines counted by reason (the live session's value rules), and whether the end line
/// was there. Not Sendable: `header` holds the log's JSON header as decoded (`Any` values).
public struct SessionLog {
    public struct Recorded<Sample: Sendable>: Sendable {
        public var sample: Sample
        public var phase: LivePhase
        public var rx: Double
    }

    public var armSpan: Double
    public var header: [String: Any]
    public var phone: [Recorded<PhoneSample>] = []
    public var watch: [Recorded<WatchSample>] = []
    public var uwb: [Recorded<UWBSample>] = []
    public var dropped: [String: Int] = [:]
    public var complete = false
    public var lines = 0
}

/// Reads a session log, bounded as runtime_ref's reader: a regular file of at most `maxLogBytes`, lines of at
/// most `maxLineBytes`; a bad header throws, a bad sample line is counted in `dropped` and skipped.
public enum SessionLogReader: Sendable {
    public static func read(_ url: URL) throws -> SessionLog {
        let attrs = try FileManager.default.attributesOfItem(atPath: url.path)
        guard (attrs[.type] as? FileAttributeType) == .typeRegular else { throw SmartPoserError.fixture("\(url.path): not a regular file") }
        let size = (attrs[.size] as? NSNumber)?.intValue ?? 0
        guard size <= SessionLogFormat.maxLogBytes else { throw SmartPoserError.fixture("\(url.path): \(size) bytes, more than \(SessionLogFormat.maxLogBytes)") }
        let data = try Data(contentsOf: url)
        var lines = data.split(separator: UInt8(ascii: "\n"), omittingEmptySubsequences: false)
        let cut = data.last != UInt8(ascii: "\n")
        if !cut { lines.removeLast() }
        guard let first = lines.first, !(cut && lines.count == 1),
              let head = (try? JSONSerialization.jsonObject(with: Data(first))) as? [String: Any],
              head["format"] as? String == SessionLogFormat.format, (head["version"] as? NSNumber)?.intValue == SessionLogFormat.version,
              let span = (head["arm_span"] as? NSNumber)?.doubleValue, Layout.armSpanRange.contains(span) else {
            throw SmartPoserError.fixture("\(url.path): line 1 is not a \(SessionLogFormat.format) version \(SessionLogFormat.version) header")
        }
        var log = SessionLog(armSpan: span, header: head)
        log.lines = lines.count
        for (k, raw) in lines.enumerated().dropFirst() {
            if let reason = parse(Data(raw), cut: cut && k == lines.count - 1, into: &log) { log.dropped[reason, default: 0] += 1 }
        }
        return log
    }

    /// A sample line's fields; a field of the wrong JSON type (true for a number, text for a list) fails the line.
    struct Line: Decodable {
        var type: String?
        var t: Double?
        var q: [Double]?
        var a: [Double]?
        var d: Double?
        var phase: String?
        var rx: Double?
    }

    /// nil when the line was taken, else the reason it was dropped.
    static func parse(_ raw: Data, cut: Bool, into log: inout SessionLog) -> String? {
        if cut { return "cut short" }
        if raw.count + 1 > SessionLogFormat.maxLineBytes { return "line longer than \(SessionLogFormat.maxLineBytes) bytes" }
        guard (try? JSONSerialization.jsonObject(with: raw)) is [String: Any] else { return "not JSON" }
        if log.complete { return "after the end line" }
        guard let obj = try? JSONDecoder().decode(Line.self, from: raw) else { return "a field of the wrong type" }
        guard let type = obj.type else { return "field 'type' missing" }
        if type == "end" { log.complete = true; return nil }
        guard let t = obj.t, t.isFinite, abs(t) <= SessionLimits.maxAbsTimestamp else { return "field 't' must be a finite number of seconds" }
        guard let rx = obj.rx, rx.isFinite else { return "field 'rx' must be a finite number of seconds" }
        guard let phase = LivePhase(rawValue: obj.phase ?? "live") else { return "field 'phase' unknown" }
        switch type {
        case "uwb":
            if let v = obj.d, !(v.isFinite && v >= 0 && v <= SessionLimits.maxDistance) { return "field 'd' must be null or metres" }
            let d = obj.d
            log.uwb.append(.init(sample: UWBSample(timestamp: t, distance: d), phase: phase, rx: rx))
        case "phone", "watch":
            guard let q = obj.q, q.count == 4, q.allSatisfy(\.isFinite) else { return "field 'q' must be a list of 4 finite numbers" }
            guard let a = obj.a, a.count == 3, a.allSatisfy(\.isFinite) else { return "field 'a' must be a list of 3 finite numbers" }
            let norm = (q.map { $0 * $0 }.reduce(0, +)).squareRoot()
            guard abs(norm - 1) <= Layout.quaternionNormTolerance else { return "field 'q' is not a unit quaternion" }
            guard a.allSatisfy({ abs($0) <= SessionLimits.maxAccelerationG }) else { return "field 'a' beyond \(SessionLimits.maxAccelerationG) g" }
            let s = DeviceSample(timestamp: t, attitude: Quaternion(x: q[0] / norm, y: q[1] / norm, z: q[2] / norm, w: q[3] / norm),
                                 userAccelerationG: Vec3(a[0], a[1], a[2]))
            if type == "phone" { log.phone.append(.init(sample: s, phase: phase, rx: rx)) } else { log.watch.append(.init(sample: s, phase: phase, rx: rx)) }
        default:
            return "field 'type' is not phone, watch, uwb or end"
        }
        return nil
    }
}
