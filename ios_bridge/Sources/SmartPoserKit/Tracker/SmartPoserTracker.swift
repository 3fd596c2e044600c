/// The async front door: owns a `SmartPoserSession` and the sources that feed it (Core Motion on the phone,
/// the watch link, Nearby Interaction, or a recording), and hands out the poses as an `AsyncStream`.
///
/// ```swift
/// let tracker = SmartPoserTracker(session: try SmartPoserSession(model: defaultModel(), armSpan: 1.72, calibration: cal),
///                                 sources: [.phone(MotionSource()), .watch(receiver), .uwb(uwb)])
/// for await pose in tracker.poses { show(pose) }
/// ```
///
/// An actor: the session and its model (a `CoreMLPoseModel`'s Core ML state included) belong to the tracker's
/// isolation domain, so every sample is pushed, and every prediction runs, on the tracker, off the caller's
/// actor (the main actor of an app), one at a time. The session is not `Sendable`: the compiler refuses to
/// share it with a second task (it can only be handed over, `sending`, as here), so two sources cannot push
/// into it at once; through the tracker they are serialised.
///
/// The rules are the session's: the tracker adds no rule of its own. Typed samples are tagged with `phase`
/// when the tracker takes them (set it as the user goes through the still and T-pose phases); a recording's
/// events carry their own. Counters are the session's `stats`; poses the consumer was too slow for are
/// dropped, the newest kept (`poseBuffer` of them), and counted in `droppedPoses`.
///
/// One run per tracker: the first read of `poses` starts every source; the run ends when every source has
/// ended (a recording's last event; the session's `finish()` then gives the poses still waiting) or when the
/// consumer goes away (its task cancelled or the stream released), which stops every source. A later read of
/// `poses` gives a finished stream.
public actor SmartPoserTracker {
    /// The sources the run starts.
    public nonisolated let sources: [SampleSource]
    /// Poses the stream holds for a slow consumer (the newest are kept).
    public nonisolated let poseBuffer: Int

    private let session: SmartPoserSession
    /// The calibration phase typed samples are tagged with.
    public private(set) var phase: LivePhase
    /// Poses pushed out of the stream's buffer because the consumer was slow.
    public private(set) var droppedPoses = 0
    private var out: AsyncStream<Pose>.Continuation?
    private nonisolated let run = Locked(RunState.idle)

    private enum RunState: Sendable {
        case idle
        case running(Task<Void, Never>)
        case finished
    }

    /// - Parameters:
    ///   - session: handed over (`sending`): from now on only the tracker touches it and its model.
    ///   - sources: what feeds the session once `poses` is read.
    ///   - phase: the calibration phase of the first typed samples (`.live` with a stored calibration).
    ///   - poseBuffer: poses held for a slow consumer (at least 1).
    public init(session: sending SmartPoserSession, sources: [SampleSource], phase: LivePhase = .live,
                poseBuffer: Int = StreamLimits.poseBuffer) {
        self.session = session
        self.sources = sources
        self.phase = phase
        self.poseBuffer = max(1, poseBuffer)
    }

    // MARK: - state (async from outside)

    /// The session's counters (`SmartPoserSession.stats`).
    public var stats: SessionStats { session.stats }
    /// The session's calibration, once it has one (store it: `Calibration` is Codable).
    public var calibration: Calibration? { session.calibration }
    /// True from the first read of `poses` until the run ended.
    public var isRunning: Bool {
        if case .running = run.current { return true }
        return false
    }

    /// Tag the typed samples taken from now on with `phase` (the user is still, in a T-pose, live or idle).
    public func setPhase(_ phase: LivePhase) { self.phase = phase }

    /// Calibrate from raw phase samples (`SmartPoserSession.calibrate`); the poses of the samples that were
    /// waiting for calibration go to `poses`.
    public func calibrate(stillPhone: [PhoneSample], stillWatch: [WatchSample], tposePhone: [PhoneSample],
                          tposeWatch: [WatchSample]) throws {
        emit(try session.calibrate(stillPhone: stillPhone, stillWatch: stillWatch, tposePhone: tposePhone, tposeWatch: tposeWatch))
    }

    // MARK: - the run

    /// The poses, in order. The first read starts the sources; its consumer going away stops them.
    public nonisolated var poses: AsyncStream<Pose> {
        let (stream, continuation) = AsyncStream.makeStream(of: Pose.self, bufferingPolicy: .bufferingNewest(poseBuffer))
        let task: Task<Void, Never>? = run.withLock { state in
            guard case .idle = state else { return nil }
            // started here, before `poses` returns: a sample that arrives from now on is buffered, not lost
            let pumps = sources.map { $0.start() }
            let task = Task { await self.drive(pumps, into: continuation) }
            state = .running(task)
            return task
        }
        guard let task else {
            continuation.finish()
            return stream
        }
        continuation.onTermination = { _ in task.cancel() }
        return stream
    }

    /// Stop every source and end the run (the poses stream finishes); returns once they are stopped.
    public nonisolated func stop() async {
        let task: Task<Void, Never>? = run.withLock { state in
            switch state {
            case .idle:
                state = .finished
                return nil
            case let .running(task): return task
            case .finished: return nil
            }
        }
        task?.cancel()
        await task?.value
    }

    /// Returns when the run has ended: every source ended or stopped, the poses stream finished (at once when
    /// `poses` was never read).
    public nonisolated func waitUntilFinished() async {
        guard case let .running(task) = run.current else { return }
        await task.value
    }

    private func drive(_ pumps: [SampleSource.Pump], into continuation: AsyncStream<Pose>.Continuation) async {
        out = continuation
        await withTaskGroup(of: Void.self) { group in
            for pump in pumps {
                group.addTask { await pump { input in await self.take(input) } }
            }
        }
        // every source ended by itself: the frames still waiting for watch samples
        if !Task.isCancelled { emit(session.finish()) }
        out = nil
        continuation.finish()
        run.withLock { $0 = .finished }
    }

    /// One input into the session (its rules), and the poses it completed into the stream.
    private func take(_ input: SampleInput) {
        switch input {
        case let .phone(s): emit(session.push(phone: s, phase: phase))
        case let .watch(s): emit(session.push(watch: s, phase: phase))
        case let .uwb(s): emit(session.push(uwb: s, phase: phase))
        case let .event(e): emit(session.push(e))
        }
    }

    private func emit(_ poses: [Pose]) {
        guard let out else { return }
        for pose in poses {
            if case .dropped = out.yield(pose) { droppedPoses += 1 }
        }
    }
}
