import Foundation

/// The one object an app uses: push phone, watch and UWB samples tagged with their calibration phase, get
/// poses. The Swift twin of runtime_ref's `SmartPoserSession` (runtime_ref/live_session.py): the same rules,
/// checked on the shared conformance fixture (docs/frame_layout.md, "Live sessions").
///
/// Pipeline: `FrameAssembling` (three streams -> 25 Hz frames) -> `Calibration.apply` -> `FeatureEncoding`
/// -> `StreamingPoseModel` -> `PoseDecoding` (metres, 200 ms behind). The three stages are injected (the
/// package's implementations by default), the model is either kind (a `WindowPoseModel` is wrapped in a
/// `RollingWindowModel`).
///
/// Count and drop: every sample is either accepted or dropped and counted by reason in `stats`
/// (`DropReason`); a dropped sample leaves the session as it was, and no sample makes it throw. Still and
/// T-pose samples are kept (the latest `SessionLimits.maxPhaseSamples` per device); live samples wait for
/// calibration (at most `SessionLimits.maxWaiting`), which runs once live samples of both devices are in.
/// Calibration leaves outliers out (`Calibration.calibrate`; `stats.calibrationOutliers`). A failed
/// calibration is not final: the failed phase's samples are forgotten (`stats.calibrationError` names it),
/// live samples are dropped (`calibrationFailed`) until new samples of a calibration phase arrive (the user
/// repeats it), and then calibration runs again. A stored calibration (`init(calibration:)`) or
/// `calibrate(...)` skips that. A silence of more than
/// `SessionLimits.maxGap` between frames restarts the model's warm-up. Only configuration errors
/// throw: a model of another window or lag, an implausible arm span or bone length.
///
/// Not Sendable (its conformance is unavailable, below): the compiler keeps a session, and the model it
/// drives, in one isolation domain, so two threads or tasks can never push into it at once. Use it
/// synchronously from one place (tests, benchmarks, an app's own serial context), or hand it to a
/// `SmartPoserTracker` (an actor), which gives the poses as an `AsyncStream`.
public final class SmartPoserSession: SampleSink {
    public let model: StreamingPoseModel
    public let encoder: any FeatureEncoding
    public let decoder: any PoseDecoding
    public private(set) var assembler: any FrameAssembling
    public private(set) var calibration: Calibration?
    public private(set) var stats = SessionStats()
    /// `stats.staleFrames`.
    public var staleFrames: Int { stats.staleFrames }

    private var clock: FrameClock
    private var still = (phone: PhaseSamples(), watch: PhaseSamples())
    private var tpose = (phone: PhaseSamples(), watch: PhaseSamples())
    private var waiting: [(kind: SampleKind, sample: QueuedSample)] = []
    private var liveSeen: Set<SampleKind> = []
    private var latest: [SampleKind: Double] = [:]
    private var jump: (kind: SampleKind, t: Double)?
    private var frameIndex = 0
    /// Calibration-phase device samples taken so far, and its value when calibration last failed.
    private var generation = 0
    private var failedAt: Int?

    /// - Parameters:
    ///   - model: `SmartPoserKit.defaultModel()`, a `CoreMLPoseModel` or any `StreamingPoseModel`.
    ///   - armSpan: the wearer's arm span in metres (1.0 - 2.5).
    ///   - upperArm / forearm: the wearer's measured bone lengths in metres (default: the arm span's proportions).
    ///   - calibration: a stored calibration, or nil to calibrate from the still and T-pose samples.
    ///   - assembler / encoder / decoder: the stages; nil: `FrameAssembler()`, `FeatureEncoder(armSpan:)`,
    ///     `PoseDecoder(armSpan:upperArm:forearm:)`. An injected encoder must use `armSpan`.
    public init(model: StreamingPoseModel, armSpan: Double, upperArm: Double? = nil, forearm: Double? = nil,
                calibration: Calibration? = nil, assembler: (any FrameAssembling)? = nil, encoder: (any FeatureEncoding)? = nil,
                decoder: (any PoseDecoding)? = nil) throws {
        guard model.window == Layout.window, model.outputLag == Layout.outputLag else {
            throw SmartPoserError.modelMismatch("window \(model.window) / output lag \(model.outputLag); expected \(Layout.window) / \(Layout.outputLag)")
        }
        let defaultEncoder = try FeatureEncoder(armSpan: armSpan)
        let defaultDecoder = try PoseDecoder(armSpan: armSpan, upperArm: upperArm, forearm: forearm)
        if let encoder, encoder.armSpan != armSpan {
            throw SmartPoserError.invalidSample(field: "encoder.armSpan", index: nil, reason: "\(encoder.armSpan) m, the session's is \(armSpan) m")
        }
        self.model = model
        self.encoder = encoder ?? defaultEncoder
        self.decoder = decoder ?? defaultDecoder
        self.assembler = assembler ?? FrameAssembler()
        self.calibration = calibration
        clock = FrameClock(window: model.window, lag: model.outputLag)
    }

    /// A stateless model, run on a rolling window (`model.streaming()`).
    public convenience init(model: WindowPoseModel, armSpan: Double, upperArm: Double? = nil, forearm: Double? = nil,
                            calibration: Calibration? = nil, assembler: (any FrameAssembling)? = nil,
                            encoder: (any FeatureEncoding)? = nil, decoder: (any PoseDecoding)? = nil) throws {
        guard model.window == Layout.window, model.outputIndex == Layout.outputIndex else {
            throw SmartPoserError.modelMismatch("window \(model.window) / output index \(model.outputIndex); expected \(Layout.window) / \(Layout.outputIndex)")
        }
        try self.init(model: model.streaming(), armSpan: armSpan, upperArm: upperArm, forearm: forearm, calibration: calibration,
                      assembler: assembler, encoder: encoder, decoder: decoder)
    }

    /// Calibrate from the side-by-side and T-pose phases' raw samples (see `Calibration.calibrate`) instead of
    /// the tagged samples; live samples waiting for calibration are then fed. Returns the poses they completed.
    @discardableResult
    public func calibrate(stillPhone: [PhoneSample], stillWatch: [WatchSample], tposePhone: [PhoneSample], tposeWatch: [WatchSample]) throws -> [Pose] {
        var outliers = CalibrationOutliers()
        calibration = try Calibration.calibrate(stillPhone: stillPhone, stillWatch: stillWatch, tposePhone: tposePhone,
                                                tposeWatch: tposeWatch, outliers: &outliers)
        stats.calibrationError = nil
        stats.calibrationOutliers = stats.calibrationOutliers + outliers
        return replayWaiting()
    }

    // MARK: - input

    /// A phone sample; returns the poses it completed (often none).
    @discardableResult
    public func push(phone: PhoneSample, phase: LivePhase = .live) -> [Pose] { accept(.phone, .device(phone), phase) }
    /// A watch sample (late and out of order is expected); returns the poses it completed.
    @discardableResult
    public func push(watch: WatchSample, phase: LivePhase = .live) -> [Pose] { accept(.watch, .device(watch), phase) }
    /// A UWB reading (nil distance: no reading); returns the poses it completed.
    @discardableResult
    public func push(uwb: UWBSample, phase: LivePhase = .live) -> [Pose] { accept(.uwb, .uwb(uwb), phase) }

    /// An untyped sample (a recording, the wire format): an unknown kind or phase is dropped and counted.
    @discardableResult
    public func push(_ event: SampleEvent) -> [Pose] {
        guard let kind = SampleKind(rawValue: event.kind) else { return drop(.unknownKind) }
        guard let phase = LivePhase(rawValue: event.phase) else { return drop(.unknownPhase) }
        if kind == .uwb { return accept(kind, .uwb(UWBSample(timestamp: event.t, distance: event.d)), phase) }
        // a missing or malformed vector reads as NaN, so it is dropped in the order of the checks
        let q = event.q?.count == 4 ? event.q! : [Double](repeating: .nan, count: 4)
        let a = event.a?.count == 3 ? event.a! : [Double](repeating: .nan, count: 3)
        let s = DeviceSample(timestamp: event.t, attitude: Quaternion(x: q[0], y: q[1], z: q[2], w: q[3]), userAccelerationG: Vec3(a[0], a[1], a[2]))
        return accept(kind, .device(s), phase)
    }

    /// The sender is done: the poses of the frames still waiting for watch samples.
    public func finish() -> [Pose] { calibration == nil ? [] : frames(assembler.flush()) }

    /// Start a new stream with the same calibration: empty assembler, model state and counters.
    public func reset() {
        assembler.reset()
        model.reset()
        clock.reset()
        waiting = []
        liveSeen = []
        latest = [:]
        jump = nil
        frameIndex = 0
        stats = SessionStats()
    }

    // MARK: - the rules (runtime_ref/live_session.py, in its order)

    private func drop(_ reason: DropReason) -> [Pose] {
        stats.dropped[reason, default: 0] += 1
        return []
    }

    /// Why the sample's values are refused, or nil (then a device sample's quaternion is normalised).
    private func check(_ sample: inout QueuedSample) -> DropReason? {
        switch sample {
        case let .uwb(u):
            if let d = u.distance, !(d.isFinite && d >= 0 && d <= SessionLimits.maxDistance) { return .badDistance }
            return nil
        case let .device(s):
            let q = s.attitude
            let n = q.norm
            let tol = Layout.quaternionNormTolerance
            guard q.x.isFinite, q.y.isFinite, q.z.isFinite, q.w.isFinite, n >= 1 - tol, n <= 1 + tol else { return .badQuaternion }
            let a = s.userAccelerationG
            guard a.isFinite, max(abs(a.x), abs(a.y), abs(a.z)) <= SessionLimits.maxAccelerationG else { return .badAcceleration }
            var v = s
            v.attitude = Quaternion(x: q.x / n, y: q.y / n, z: q.z / n, w: q.w / n)
            sample = .device(v)
            return nil
        }
    }

    private func accept(_ kind: SampleKind, _ raw: QueuedSample, _ phase: LivePhase) -> [Pose] {
        let t = raw.timestamp
        guard t.isFinite, abs(t) <= SessionLimits.maxAbsTimestamp else { return drop(.badTimestamp) }
        var sample = raw
        if let reason = check(&sample) { return drop(reason) }
        switch phase {
        case .idle:
            stats.accepted += 1
            return []
        case .still, .tpose:
            if case let .device(s) = sample {
                switch (phase, kind) {
                case (.still, .phone): still.phone.append(s)
                case (.still, _): still.watch.append(s)
                case (_, .phone): tpose.phone.append(s)
                default: tpose.watch.append(s)
                }
                generation += 1
            }
            stats.accepted += 1
            return []
        case .live:
            break
        }
        guard clockAccepts(kind, t) else { return drop(.futureTimestamp) }
        guard calibration != nil else { return wait(kind, sample) }
        return feed(kind, sample, counted: false)
    }

    /// False for a timestamp far ahead of every stream, unless another stream confirms it (a real pause).
    private func clockAccepts(_ kind: SampleKind, _ t: Double) -> Bool {
        guard let newest = latest.values.max() else { return true }
        if t <= newest + SessionLimits.maxLead { return true }
        if let j = jump, j.kind != kind, abs(j.t - t) < SessionLimits.maxLead {
            jump = nil
            return true
        }
        jump = (kind, t)
        return false
    }

    private func noteLatest(_ kind: SampleKind, _ t: Double) { latest[kind] = max(t, latest[kind] ?? -.infinity) }

    private func wait(_ kind: SampleKind, _ sample: QueuedSample) -> [Pose] {
        if failedAt == generation { return drop(.calibrationFailed) }  // until a calibration phase is repeated
        if waiting.count >= SessionLimits.maxWaiting {
            waiting.removeFirst()
            stats.dropped[.waitingOverflow, default: 0] += 1
            stats.accepted -= 1  // that sample, counted accepted on arrival, is now dropped
        }
        waiting.append((kind, sample))
        liveSeen.insert(kind)
        noteLatest(kind, sample.timestamp)
        stats.accepted += 1
        guard liveSeen.contains(.phone), liveSeen.contains(.watch) else { return [] }
        var outliers = CalibrationOutliers()
        do {
            calibration = try Calibration.calibrate(stillPhone: still.phone.samples, stillWatch: still.watch.samples,
                                                    tposePhone: tpose.phone.samples, tposeWatch: tpose.watch.samples,
                                                    outliers: &outliers)
        } catch {
            calibrationFailed(error)
            return []
        }
        stats.calibrationError = nil
        stats.calibrationOutliers = stats.calibrationOutliers + outliers
        return replayWaiting()
    }

    /// The waiting samples are dropped, and the failed phase's samples forgotten (both phases' for an error
    /// that names none): live samples are dropped until a calibration phase is repeated.
    private func calibrationFailed(_ error: Error) {
        let e = error as? SmartPoserError ?? .invalidSample(field: "calibration", index: nil, reason: "\(error)")
        stats.calibrationsFailed += 1
        stats.calibrationError = e
        stats.dropped[.calibrationFailed, default: 0] += waiting.count
        stats.accepted -= waiting.count
        waiting = []
        liveSeen = []
        for phase in e.calibrationPhase.map({ [$0] }) ?? CalibrationPhase.allCases {
            switch phase {
            case .still: still.phone.removeAll(); still.watch.removeAll()
            case .tpose: tpose.phone.removeAll(); tpose.watch.removeAll()
            }
        }
        failedAt = generation
    }

    private func replayWaiting() -> [Pose] {
        let queued = waiting
        waiting = []
        return queued.flatMap { feed($0.kind, $0.sample, counted: true) }
    }

    /// Into the assembler; `counted`: the sample was counted accepted when it arrived (it waited).
    private func feed(_ kind: SampleKind, _ sample: QueuedSample, counted: Bool) -> [Pose] {
        let made: [AssembledFrame]
        do {
            switch sample {
            case let .device(s): made = kind == .phone ? try assembler.push(phone: s) : try assembler.push(watch: s)
            case let .uwb(u): made = try assembler.push(uwb: u)
            }
        } catch {
            if counted { stats.accepted -= 1 }
            return drop(.refused)
        }
        if !counted { stats.accepted += 1 }
        noteLatest(kind, sample.timestamp)
        return frames(made)
    }

    /// Frames before the first UWB reading are skipped; stale frames and refused ones are counted and skipped.
    private func frames(_ made: [AssembledFrame]) -> [Pose] {
        guard let cal = calibration else { return [] }
        var poses: [Pose] = []
        for f in made {
            defer { frameIndex += 1 }
            guard f.distance.isFinite else { continue }
            guard f.usable else { stats.staleFrames += 1; continue }
            let out: ModelOutput?
            let restart = clock.restarts(at: f.t)
            do {
                let c = try cal.apply(phone: f.phone, watch: f.watch, index: frameIndex)
                let feats = try encoder.encode(phoneRot: c.phoneRot, watchRot: c.watchRot, phoneAcc: c.phoneAcc, watchAcc: c.watchAcc,
                                               distance: f.distance, index: frameIndex)
                if restart { model.reset() }
                out = try model.push(frame: feats)
            } catch {
                stats.refusedFrames += 1
                continue
            }
            guard let due = clock.push(timestamp: f.t, restart: restart), let out else { continue }
            poses.append(decoder.decode(joints: out.joints, distance: out.distance, frameIndex: due.index, timestamp: due.timestamp, ready: due.ready))
            stats.poses += 1
        }
        return poses
    }
}

/// A session is mutable state without a lock: it must never be shared across isolation domains (hand it
/// over with `sending`, as `SmartPoserTracker.init` takes it).
@available(*, unavailable, message: "a SmartPoserSession belongs to one isolation domain; share it through a SmartPoserTracker")
extension SmartPoserSession: Sendable {}
