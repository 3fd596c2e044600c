import Foundation

/// Merges the phone's 25 Hz stream, the watch's late and jittered stream and the ~5 Hz UWB stream onto the
/// 25 Hz clock, with the rules of runtime_ref/assembler.py:
/// - every phone sample makes one frame at its timestamp;
/// - the watch sample nearest in time (no interpolation); a frame waits until a watch sample at or after its
///   time arrived, or a phone sample more than `watchWait` newer arrived; `watchStale` beyond `watchStaleLimit`;
/// - the most recent valid UWB distance at or before the frame is held (a nil reading holds the previous
///   value); `uwbStale` when the hold is older than `uwbStaleLimit` or no reading arrived yet;
/// - phone timestamps must increase; watch and UWB samples may arrive out of order (kept sorted), a repeated
///   timestamp is an error. After any error the assembler is unchanged.
public struct FrameAssembler: FrameAssembling, Sendable {
    public static let watchStaleLimit = 0.2
    public static let uwbStaleLimit = 1.0
    public static let watchWait = 0.12
    static let capacity = 64

    public var watchStaleLimit = FrameAssembler.watchStaleLimit
    public var uwbStaleLimit = FrameAssembler.uwbStaleLimit
    public var watchWait = FrameAssembler.watchWait

    private var pending: [DeviceSample] = []
    private var watch: [DeviceSample] = []
    private var uwb: [(t: Double, d: Double)] = []
    private var lastPhone = -Double.infinity
    public private(set) var counts = (phone: 0, watch: 0, uwb: 0)

    public init() {}

    public mutating func push(phone s: PhoneSample) throws -> [AssembledFrame] {
        let i = counts.phone
        let t = try checkedTime(s.timestamp, stream: "phone", index: i)
        guard t > lastPhone else { throw SmartPoserError.timestampNotIncreasing(stream: "phone", index: i, time: t, previous: lastPhone) }
        var v = s
        v.attitude = try s.attitude.validated(field: "phone_quat", index: i)
        _ = try checkedVector(s.userAccelerationG, field: "phone_acc", index: i)
        lastPhone = t
        counts.phone += 1
        pending.append(v)
        return drain(phoneNow: t)
    }

    public mutating func push(watch s: WatchSample) throws -> [AssembledFrame] {
        let i = counts.watch
        let t = try Self.lateTime(s.timestamp, stream: "watch", index: i, held: watch.lazy.map { $0.timestamp })
        var v = s
        v.attitude = try s.attitude.validated(field: "watch_quat", index: i)
        _ = try checkedVector(s.userAccelerationG, field: "watch_acc", index: i)
        counts.watch += 1
        Self.insertSorted(&watch, v, at: watch.firstIndex(where: { $0.timestamp > t }) ?? watch.count)
        return drain(phoneNow: lastPhone)
    }

    public mutating func push(uwb s: UWBSample) throws -> [AssembledFrame] {
        let i = counts.uwb
        let t = try Self.lateTime(s.timestamp, stream: "uwb", index: i, held: uwb.lazy.map { $0.t })
        if let d = s.distance, !d.isNaN {  // NaN, like nil, is "no reading"
            guard d.isFinite, d >= 0 else { throw SmartPoserError.invalidSample(field: "uwb.distance", index: i, reason: "\(d) m is not a valid range") }
        }
        counts.uwb += 1
        if let d = s.distance, !d.isNaN {
            Self.insertSorted(&uwb, (t, d), at: uwb.firstIndex(where: { $0.t > t }) ?? uwb.count)
        }
        return drain(phoneNow: lastPhone)
    }

    /// Insert at `k` in a buffer of at most `capacity`, as runtime_ref's `_insert_sorted`: when full, the
    /// oldest held sample goes first, so a late sample older than all of them is still kept.
    private static func insertSorted<T>(_ buffer: inout [T], _ item: T, at k: Int) {
        var k = k
        if buffer.count >= capacity {
            buffer.removeFirst()
            k -= 1
        }
        buffer.insert(item, at: max(k, 0))
    }

    /// A watch or UWB timestamp: finite, and not one already held (these streams may arrive out of order).
    private static func lateTime<S: Sequence>(_ time: Double, stream: String, index: Int, held: S) throws -> Double where S.Element == Double {
        let t = try checkedTime(time, stream: stream, index: index)
        guard !held.contains(t) else {
            throw SmartPoserError.invalidSample(field: "\(stream).timestamp", index: index, reason: "repeats an earlier sample (\(t) s)")
        }
        return t
    }

    /// Forget every sample (a new stream); the limits stay.
    public mutating func reset() {
        pending = []
        watch = []
        uwb = []
        lastPhone = -.infinity
        counts = (0, 0, 0)
    }

    /// Assemble every waiting frame with what has arrived (end of a stream).
    public mutating func flush() -> [AssembledFrame] { drain(phoneNow: .infinity) }

    private mutating func drain(phoneNow: Double) -> [AssembledFrame] {
        var out: [AssembledFrame] = []
        let latestWatch = watch.last?.timestamp ?? -.infinity
        while let first = pending.first {
            if latestWatch < first.timestamp && phoneNow <= first.timestamp + watchWait { break }
            pending.removeFirst()
            out.append(assemble(first))
        }
        return out
    }

    private func assemble(_ p: DeviceSample) -> AssembledFrame {
        let t = p.timestamp
        var w = DeviceSample(timestamp: .nan, attitude: Quaternion(x: 0, y: 0, z: 0, w: 1), userAccelerationG: .zero)
        var dt = Double.nan
        var best = Double.infinity
        for s in watch where abs(s.timestamp - t) < best {  // first minimum, as numpy's argmin
            best = abs(s.timestamp - t)
            w = s
            dt = s.timestamp - t
        }
        var distance = Double.nan
        var age = Double.infinity
        if let held = uwb.last(where: { $0.t <= t }) {
            distance = held.d
            age = t - held.t
        }
        return AssembledFrame(t: t, phone: p, watch: w, watchDt: dt, distance: distance, uwbAge: age,
                              watchStale: !(abs(dt) <= watchStaleLimit), uwbStale: !(age <= uwbStaleLimit))
    }
}
