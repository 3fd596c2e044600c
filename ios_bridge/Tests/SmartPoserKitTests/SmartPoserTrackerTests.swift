import Foundation
import XCTest

@testable import SmartPoserKit

/// The async tracker drives the synchronous session: the same poses and counters on the conformance fixture,
/// the newest poses and a count of the dropped for a slow consumer, and two producers serialised.
final class SmartPoserTrackerTests: XCTestCase {
    func conformance() throws -> ConformanceFixture { try ConformanceFixtureTests.fixture() }

    static func referenceModel() throws -> ReferencePoseModel {
        try ReferencePoseModel(url: GoldenFixtureTests.dir.appendingPathComponent("weights.json"))
    }

    func testTrackerGivesTheSessionsPosesAndCountersOnTheConformanceFixture() async throws {
        let fx = try conformance()
        let events = fx.events.map(\.sample)
        let sync = TrackerInputs.synchronous(events.map(SampleInput.event), try SmartPoserSession(model: Self.referenceModel(), armSpan: fx.armSpan))

        let session = try SmartPoserSession(model: Self.referenceModel(), armSpan: fx.armSpan)
        let tracker = SmartPoserTracker(session: session, sources: [.recording(events)], poseBuffer: events.count)
        var poses: [Pose] = []
        for await pose in tracker.poses { poses.append(pose) }

        XCTAssertEqual(poses.count, fx.poses.count)
        XCTAssertEqual(poses, sync.poses, "the tracker's poses are the session's, bit for bit")
        let stats = await tracker.stats
        XCTAssertEqual(stats, sync.stats, "the same counters, outliers and calibration error")
        ConformanceFixtureTests.assertStats(stats, fx.expected, "through the tracker")
        XCTAssertEqual(stats.accepted + stats.droppedTotal, events.count, "every sample counted once")
        let dropped = await tracker.droppedPoses
        XCTAssertEqual(dropped, 0)
        let running = await tracker.isRunning
        XCTAssertFalse(running, "the recording ended: so did the run")
        var again = 0
        for await _ in tracker.poses { again += 1 }
        XCTAssertEqual(again, 0, "one run per tracker: a later read is a finished stream")
    }

    func testASlowConsumerGetsTheNewestPosesAndTheCountOfTheDropped() async throws {
        let inputs = TrackerInputs.steady(frames: 200)
        let sync = TrackerInputs.synchronous(inputs, try SmartPoserSession(model: FixedArmModel(), armSpan: 1.7, calibration: TrackerInputs.calibration))
        XCTAssertGreaterThan(sync.poses.count, 150)

        let session = try SmartPoserSession(model: FixedArmModel(), armSpan: 1.7, calibration: TrackerInputs.calibration)
        let tracker = SmartPoserTracker(session: session, sources: [.replay(inputs)], poseBuffer: 16)
        let poses = tracker.poses
        await tracker.waitUntilFinished()  // the consumer reads nothing until every pose was made
        let got = await TrackerInputs.collect(poses)
        XCTAssertEqual(got, Array(sync.poses.suffix(16)), "the newest 16, in order")
        let dropped = await tracker.droppedPoses
        XCTAssertEqual(dropped, sync.poses.count - 16)
        let stats = await tracker.stats
        XCTAssertEqual(stats, sync.stats, "a slow consumer changes what it sees, not what the session counted")
    }

    /// The user goes through the still and T-pose phases and then moves: the tracker tags each typed sample
    /// with its phase at the time, so the session calibrates from the first two and tracks the third, exactly
    /// as a synchronous session given the same tags.
    func testTrackerTagsTypedSamplesWithItsPhase() async throws {
        let cal = CalibrationSamples()
        func pairs(_ phone: [DeviceSample], _ watch: [DeviceSample]) -> [SampleInput] {
            zip(phone, watch).flatMap { [SampleInput.phone($0), .watch($1)] }
        }
        func later(_ input: SampleInput) -> SampleInput {  // live samples from t = 10 s on
            switch input {
            case var .phone(s): s.timestamp += 10; return .phone(s)
            case var .watch(s): s.timestamp += 10; return .watch(s)
            case var .uwb(s): s.timestamp += 10; return .uwb(s)
            case .event: return input
            }
        }
        let plan: [(phase: LivePhase, inputs: [SampleInput])] = [
            (.still, pairs(cal.stillPhone, cal.stillWatch)), (.tpose, pairs(cal.tposePhone, cal.tposeWatch)),
            (.live, TrackerInputs.steady(frames: 40).map(later)),
        ]
        // the steps, with the phase switch before the first sample of each phase
        let steps = plan.flatMap { phase, inputs in inputs.enumerated().map { (switchTo: $0.offset == 0 ? phase : nil, input: $0.element) } }

        let sync = try SmartPoserSession(model: FixedArmModel(), armSpan: 1.7)
        var syncPoses: [Pose] = []
        for (phase, inputs) in plan {
            for input in inputs {
                switch input {
                case let .phone(s): syncPoses += sync.push(phone: s, phase: phase)
                case let .watch(s): syncPoses += sync.push(watch: s, phase: phase)
                case let .uwb(s): syncPoses += sync.push(uwb: s, phase: phase)
                case let .event(e): syncPoses += sync.push(e)
                }
            }
        }
        syncPoses += sync.finish()

        let box = Locked<SmartPoserTracker?>(nil)
        let next = Locked(0)
        // a source made on demand: it switches the phase when it reaches a new one, after every earlier sample
        // was taken (the tracker awaits each delivery before asking for the next)
        let user = SampleSource(name: "user") {
            AsyncStream(unfolding: {
                let k = next.withLock { n in
                    defer { n += 1 }
                    return n
                }
                guard k < steps.count else { return nil }
                if let phase = steps[k].switchTo { await box.current?.setPhase(phase) }
                return steps[k].input
            })
        }
        let session = try SmartPoserSession(model: FixedArmModel(), armSpan: 1.7)
        let tracker = SmartPoserTracker(session: session, sources: [user], phase: .idle)
        box.withLock { $0 = tracker }
        defer { box.withLock { $0 = nil } }
        let poses = await TrackerInputs.collect(tracker.poses)
        let stats = await tracker.stats
        let phase = await tracker.phase
        let calibration = await tracker.calibration
        XCTAssertEqual(phase, .live)
        XCTAssertEqual(calibration, sync.calibration)
        XCTAssertNotNil(calibration, "calibrated from the still and T-pose samples")
        XCTAssertEqual(stats.calibrationsFailed, 0)
        XCTAssertEqual(stats, sync.stats)
        XCTAssertEqual(poses, syncPoses)
        XCTAssertGreaterThan(poses.count, 20)
    }

    /// Two producers at once: each feeds its stream from its own task, the tracker takes both. Every sample is
    /// counted exactly once and the poses come out in frame order: the session was never entered twice.
    ///
    /// The unsafe form is refused by the compiler (Swift 6 language mode), so it cannot be written here
    /// (CompilerRefusalTests compiles it and checks the errors):
    ///
    ///     Task.detached { _ = session.push(phone: p) }  // error: passing closure as a 'sending' parameter
    ///     Task.detached { _ = session.push(watch: w) }  //   risks causing data races ...
    ///
    /// and a session handed to a tracker (`sending`) can no longer be used by the code that made it.
    func testTwoConcurrentProducersAreSerialisedByTheTracker() async throws {
        let frames = 300
        let session = try SmartPoserSession(model: FixedArmModel(), armSpan: 1.7, calibration: TrackerInputs.calibration)
        let (phones, phoneFeed) = AsyncStream.makeStream(of: SampleInput.self)
        let (others, otherFeed) = AsyncStream.makeStream(of: SampleInput.self)
        let tracker = SmartPoserTracker(session: session, sources: [SampleSource(name: "phone") { phones }, SampleSource(name: "watch and uwb") { others }],
                                        poseBuffer: 4 * frames)
        let poses = tracker.poses
        let producers = [
            Task.detached {
                for k in 0..<frames { phoneFeed.yield(.phone(TrackerInputs.phone(k))) }
                phoneFeed.finish()
            },
            Task.detached {
                for k in 0..<frames {
                    if k % 5 == 0 { otherFeed.yield(.uwb(TrackerInputs.uwb(k))) }
                    otherFeed.yield(.watch(TrackerInputs.watch(k)))
                }
                otherFeed.finish()
            },
        ]
        for p in producers { await p.value }
        let got = await TrackerInputs.collect(poses)
        let stats = await tracker.stats
        XCTAssertEqual(stats.accepted + stats.droppedTotal, frames + frames + frames / 5, "every sample counted exactly once")
        // how many frames find their watch and UWB samples depends on how the two tasks interleave; the
        // counters' agreement does not
        XCTAssertEqual(got.count, stats.poses, "every pose the session made reached the stream")
        XCTAssertEqual(got.map(\.frameIndex), got.map(\.frameIndex).sorted(), "poses in frame order")
        XCTAssertEqual(Set(got.map(\.frameIndex)).count, got.count, "no frame twice")
        let dropped = await tracker.droppedPoses
        XCTAssertEqual(dropped, 0)
    }

    func testReleasingThePosesStreamEndsTheRunAndItsSources() async throws {
        let session = try SmartPoserSession(model: FixedArmModel(), armSpan: 1.7, calibration: TrackerInputs.calibration)
        let (inputs, feed) = AsyncStream.makeStream(of: SampleInput.self)
        let tracker = SmartPoserTracker(session: session, sources: [SampleSource(name: "endless") { inputs }])
        do {
            var poses = tracker.poses.makeAsyncIterator()
            for input in TrackerInputs.steady(frames: 10) { feed.yield(input) }
            _ = await poses.next()  // a pose: the run is going
        }  // the consumer breaks off: stream and iterator released, nobody cancelled anything
        await tracker.waitUntilFinished()
        let running = await tracker.isRunning
        XCTAssertFalse(running)
        guard case .terminated = feed.yield(.phone(TrackerInputs.phone(99))) else {
            return XCTFail("the source's stream must have been ended with the run")
        }
    }

    func testStopEndsTheRunAndFinishesThePoses() async throws {
        let session = try SmartPoserSession(model: FixedArmModel(), armSpan: 1.7, calibration: TrackerInputs.calibration)
        let (inputs, feed) = AsyncStream.makeStream(of: SampleInput.self)
        let tracker = SmartPoserTracker(session: session, sources: [SampleSource(name: "test") { inputs }])
        let poses = tracker.poses
        for input in TrackerInputs.steady(frames: 20) { feed.yield(input) }
        let running = await tracker.isRunning
        XCTAssertTrue(running)
        await tracker.stop()
        let after = await tracker.isRunning
        XCTAssertFalse(after)
        let got = await TrackerInputs.collect(poses)  // finishes: the run ended
        XCTAssertLessThanOrEqual(got.count, 15)
        var terminated = false
        if case .terminated = feed.yield(.phone(TrackerInputs.phone(99))) { terminated = true }
        XCTAssertTrue(terminated, "the source's stream was ended by the stop")
    }
}
