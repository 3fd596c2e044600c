// Linux: the tracker owning the Apple sources, against the frameworks' stand-ins.
#if !canImport(Darwin)
import Foundation
import XCTest

@testable import SmartPoserKit
#if os(Linux)
@testable import AppleStandIns
#endif

final class TrackerAppleSourcesTests: XCTestCase {
    struct Devices {
        let manager = CMMotionManager()
        let motion: MotionSource
        let clock = Locked(0.0)
        let uwb: UWBSource
        let watch = FakeWatchSession(), phone = FakeWatchSession()
        let receiver: WatchLinkReceiver
        let sender: WatchLinkSender

        init() {
            let clock = clock
            uwb = UWBSource(clock: { clock.current })  // the motion clock: set by `deliver`
            motion = MotionSource(manager: manager)
            watch.peer = phone
            phone.peer = watch
            receiver = WatchLinkReceiver(session: phone)
            receiver.activate()
            sender = WatchLinkSender(session: watch)
            sender.activate()
            uwb.run(peer: NIDiscoveryToken(name: "watch"))
        }

        var sources: [SampleSource] { [.phone(motion), .watch(receiver), .uwb(uwb)] }

        /// `frames` frames of each device, through the stand-ins; returns the samples delivered.
        func deliver(frames: Range<Int>) -> Int {
            for k in frames {
                let p = TrackerInputs.phone(k)
                manager.standInDeliver(CMDeviceMotion(timestamp: p.timestamp, quaternion: CMQuaternion(), userAcceleration: CMAcceleration()))
                sender.send(TrackerInputs.watch(k))
                if k % 5 == 0 {
                    clock.withLock { $0 = p.timestamp - 0.002 }
                    uwb.session(uwb.session, didUpdate: [NINearbyObject(distance: 0.5)])
                }
            }
            sender.flush()
            return frames.count * 2 + frames.filter { $0 % 5 == 0 }.count
        }
    }

    func testTheAppleSourcesFeedTheTrackerUntilTheyStop() async throws {
        let d = Devices()
        let session = try SmartPoserSession(model: FixedArmModel(), armSpan: 1.7, calibration: TrackerInputs.calibration)
        let tracker = SmartPoserTracker(session: session, sources: d.sources)
        let poses = tracker.poses
        XCTAssertTrue(d.motion.isRunning && d.receiver.isAttached && d.uwb.session.standInRunning, "reading poses started every source")
        let delivered = d.deliver(frames: 0..<40)
        d.motion.stop()
        d.receiver.stop()
        d.uwb.stop()
        _ = await TrackerInputs.collect(poses)  // every source ended: so does the run
        let stats = await tracker.stats
        XCTAssertEqual(stats.accepted + stats.droppedTotal, delivered, "every delivered sample reached the session")
        let running = await tracker.isRunning
        XCTAssertFalse(running)
    }

    func testCancellingTheConsumerStopsEverySource() async throws {
        let d = Devices()
        let session = try SmartPoserSession(model: FixedArmModel(), armSpan: 1.7, calibration: TrackerInputs.calibration)
        let tracker = SmartPoserTracker(session: session, sources: d.sources)
        let poses = tracker.poses
        XCTAssertTrue(d.motion.isRunning && d.receiver.isAttached && d.uwb.session.standInRunning, "reading poses started every source")
        _ = d.deliver(frames: 0..<30)
        let consumer = Task { await TrackerInputs.collect(poses) }
        consumer.cancel()
        _ = await consumer.value
        await tracker.waitUntilFinished()
        XCTAssertFalse(d.motion.isRunning, "Core Motion's updates stopped")
        XCTAssertFalse(d.manager.isDeviceMotionActive)
        XCTAssertFalse(d.receiver.isAttached, "the watch link detached")
        XCTAssertNil(d.phone.delegate)
        XCTAssertFalse(d.uwb.session.standInRunning, "UWB ranging paused")
        let running = await tracker.isRunning
        XCTAssertFalse(running)
        let before = await tracker.stats
        _ = d.deliver(frames: 30..<40)
        let after = await tracker.stats
        XCTAssertEqual(after, before, "nothing reaches the session after the run")
    }

    /// Core ML runs on the tracker (its isolation domain owns the model's state), not on the caller's actor.
    @MainActor
    func testCoreMLPredictionRunsOffTheCallersActor() async throws {
        XCTAssertTrue(Thread.isMainThread, "the test runs on the main actor, as an app's UI code does")
        let onMain = Locked<[Bool]>([])
        let fake = FakeStreamingModel(stateful: true)
        fake.onMainThread = onMain
        let model = try CoreMLPoseModel(model: fake.model())
        let session = try SmartPoserSession(model: model, armSpan: 1.7, calibration: TrackerInputs.calibration)
        let tracker = SmartPoserTracker(session: session, sources: [.replay(TrackerInputs.steady(frames: 40))])
        var poses = 0
        for await _ in tracker.poses { poses += 1 }
        XCTAssertGreaterThan(poses, 0)
        let ran = onMain.current
        XCTAssertGreaterThanOrEqual(ran.count, 35, "the model ran on the frames")
        XCTAssertFalse(ran.contains(true), "no prediction on the main thread")
    }
}
#endif
