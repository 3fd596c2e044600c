// Linux: the watch link's WatchConnectivity sender and receiver against the WCSession stand-in, with a
// fake session pair standing in for a paired watch and phone.
#if !canImport(Darwin)
import Foundation
import XCTest

@testable import SmartPoserKit
#if os(Linux)
@testable import AppleStandIns
#endif

final class WatchLinkSessionTests: XCTestCase {
    let id = Quaternion(x: 0, y: 0, z: 0, w: 1)

    func pair() -> (watch: FakeWatchSession, phone: FakeWatchSession) {
        let watch = FakeWatchSession(), phone = FakeWatchSession()
        watch.peer = phone
        phone.peer = watch
        return (watch, phone)
    }

    func watchSample(_ k: Int) -> WatchSample {
        WatchSample(timestamp: Double(k) * 0.04 + 0.001, attitude: id, userAccelerationG: Vec3(0, 0, Double(k) / 100))
    }

    func testSenderBatchesFiveSamplesPerMessageAndReceiverDecodesThem() throws {
        let (watch, phone) = pair()
        let sender = WatchLinkSender(session: watch)
        sender.activate()
        let received = Locked<[[WatchSample]]>([])  // the handler is @Sendable: it runs on WatchConnectivity's queue
        let receiver = WatchLinkReceiver(session: phone) { batch in received.withLock { $0.append(batch) } }
        receiver.activate()
        XCTAssertTrue(watch.delegate === sender && phone.delegate === receiver)
        let samples = (0..<12).map(watchSample)
        for s in samples { sender.send(s) }
        XCTAssertEqual(watch.sent.count, 2, "12 samples: two full batches of 5 sent, 2 waiting")
        sender.flush()
        let batches = received.current
        XCTAssertEqual(watch.sent.map { $0.count }, [6 + 5 * 64, 6 + 5 * 64, 6 + 2 * 64])
        XCTAssertEqual(batches.map { $0.count }, [5, 5, 2])
        XCTAssertEqual(Array(batches.joined()), samples)
        XCTAssertEqual(sender.sentBatches, 3)
        XCTAssertEqual(sender.failedBatches, 0)
        XCTAssertEqual(receiver.receivedBatches, 3)
        sender.flush()
        XCTAssertEqual(watch.sent.count, 3, "nothing queued: nothing sent")
    }

    func testFailedSendsAreCountedAndBadMessagesRefused() throws {
        let (watch, phone) = pair()
        let sender = WatchLinkSender(session: watch, batchSize: 2)
        sender.activate()
        let errors = Locked<[SmartPoserError]>([]), batches = Locked(0)
        let receiver = WatchLinkReceiver(session: phone, onError: { e in errors.withLock { $0.append(e) } }) { _ in
            batches.withLock { $0 += 1 }
        }
        receiver.activate()
        watch.failing = true
        sender.send(watchSample(0))
        sender.send(watchSample(1))
        XCTAssertEqual(sender.failedBatches, 1)
        XCTAssertEqual(batches.current, 0)
        receiver.session(phone, didReceiveMessageData: Data([0x53, 0x50, 0x57, 9, 1, 0]))
        receiver.session(phone, didReceiveMessageData: Data())
        XCTAssertEqual(receiver.rejectedMessages, 2)
        XCTAssertEqual(errors.current.count, 2)
        guard case .watchLink = errors.current[0] else { return XCTFail("\(errors.current[0])") }
        watch.failing = false
        sender.send(watchSample(2))
        sender.send(watchSample(3))
        XCTAssertEqual(batches.current, 1, "the link goes on after errors")
    }

    /// Watch batches through the link into a tracker, beside phone and UWB samples in the order a phone
    /// takes them: the session takes the late watch batches (frames wait for them) and every sample counts.
    func testReceiverFeedsATrackerWhoseSessionTakesLateWatchBatches() async throws {
        let (watch, phone) = pair()
        let session = try SmartPoserSession(model: FixedArmModel(), armSpan: 1.7, calibration: TrackerInputs.calibration)
        // one stream for all three, so the session takes them in this test's order (as one serial queue would)
        let (inputs, feed) = AsyncStream.makeStream(of: SampleInput.self)
        let errors = Locked<[SmartPoserError]>([])
        let receiver = WatchLinkReceiver(session: phone, onError: { e in errors.withLock { $0.append(e) } }) { batch in
            for s in batch { feed.yield(.watch(s)) }
        }
        receiver.activate()
        let sender = WatchLinkSender(session: watch)
        sender.activate()
        let tracker = SmartPoserTracker(session: session, sources: [SampleSource(name: "phone and link") { inputs }])
        let poses = tracker.poses
        feed.yield(.uwb(UWBSample(timestamp: 0, distance: 0.5)))
        for k in 0..<60 {
            if k % 5 == 4 { feed.yield(.uwb(UWBSample(timestamp: Double(k) * 0.04, distance: 0.5))) }  // 5 Hz
            feed.yield(.phone(DeviceSample(timestamp: Double(k) * 0.04, attitude: id, userAccelerationG: .zero)))
            sender.send(watchSample(k))  // arrives in batches of 5, up to 160 ms late
        }
        sender.flush()
        feed.finish()
        let got = await TrackerInputs.collect(poses)
        let stats = await tracker.stats
        XCTAssertEqual(receiver.receivedBatches, 12)
        XCTAssertTrue(errors.current.isEmpty, "\(errors.current)")
        XCTAssertEqual(stats.droppedTotal, 0, "\(stats)")
        XCTAssertEqual(stats.accepted, 60 + 60 + 13, "every sample counted once")
        XCTAssertEqual(got.count, 60 - Layout.outputLag - stats.staleFrames)
        XCTAssertLessThanOrEqual(stats.staleFrames, 4, "only the frames before the first batch lack watch data")
        XCTAssertTrue(got.allSatisfy { abs($0.distance - 0.5) < 1e-12 }, "the held UWB distance reaches the model")
    }

    /// The link's own stream: the watch's samples in order, bounded, and detached when its consumer goes away.
    func testReceiverSamplesStreamIsBoundedAndItsEndDetachesTheLink() async throws {
        let (watch, phone) = pair()
        let receiver = WatchLinkReceiver(session: phone)
        receiver.activate()
        let sender = WatchLinkSender(session: watch, batchSize: 10)
        sender.activate()
        let samples = receiver.samples
        XCTAssertTrue(receiver.isAttached)
        let n = StreamLimits.sampleBuffer + 30
        for k in 0..<n { sender.send(watchSample(k)) }
        receiver.stop()  // finishes the stream: what it holds is the newest samples
        XCTAssertFalse(receiver.isAttached)
        var got: [WatchSample] = []
        for await s in samples { got.append(s) }
        XCTAssertEqual(got, (30..<n).map(watchSample), "the newest \(StreamLimits.sampleBuffer) kept, in order")
        XCTAssertEqual(receiver.droppedSamples, 30)

        receiver.activate()
        let again = receiver.samples
        let consumer = Task { await again.reduce(0) { n, _ in n + 1 } }
        consumer.cancel()
        _ = await consumer.value
        XCTAssertFalse(receiver.isAttached, "the consumer went away: the link is detached from the session")
        XCTAssertNil(phone.delegate)
    }
}
#endif
