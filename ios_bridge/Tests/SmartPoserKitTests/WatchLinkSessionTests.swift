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
        var batches: [[WatchSample]] = []
        let receiver = WatchLinkReceiver(session: phone) { batches.append($0) }
        receiver.activate()
        XCTAssertTrue(watch.delegate === sender && phone.delegate === receiver)
        let samples = (0..<12).map(watchSample)
        for s in samples { sender.send(s) }
        XCTAssertEqual(watch.sent.count, 2, "12 samples: two full batches of 5 sent, 2 waiting")
        sender.flush()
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
        var errors: [SmartPoserError] = []
        var batches = 0
        let receiver = WatchLinkReceiver(session: phone, onError: { errors.append($0) }) { _ in batches += 1 }
        receiver.activate()
        watch.failing = true
        sender.send(watchSample(0))
        sender.send(watchSample(1))
        XCTAssertEqual(sender.failedBatches, 1)
        XCTAssertEqual(batches, 0)
        receiver.session(phone, didReceiveMessageData: Data([0x53, 0x50, 0x57, 9, 1, 0]))
        receiver.session(phone, didReceiveMessageData: Data())
        XCTAssertEqual(receiver.rejectedMessages, 2)
        XCTAssertEqual(errors.count, 2)
        guard case .watchLink = errors[0] else { return XCTFail("\(errors[0])") }
        watch.failing = false
        sender.send(watchSample(2))
        sender.send(watchSample(3))
        XCTAssertEqual(batches, 1, "the link goes on after errors")
    }

    /// A streaming model that returns a fixed arm and the distance feature of frame n-5.
    final class ZeroModel: StreamingPoseModel {
        let window = Layout.window, outputLag = Layout.outputLag
        var resets = 0
        private var distances: [Double] = []
        func push(frame: [Double]) throws -> ModelOutput? {
            distances.append(frame[0])
            guard distances.count > outputLag else { return nil }
            return ([0, 0, 0, 0, -0.15, -0.1, 0, -0.3, -0.2], distances[distances.count - 1 - outputLag])
        }
        func reset() { resets += 1; distances = [] }
    }

    func testReceiverFeedsTheSessionWhichTakesLateWatchBatches() throws {
        let (watch, phone) = pair()
        let cal = Calibration(watchAlignment: .identity, globalFromPhoneRef: .identity, phoneOffset: .identity,
                              watchOffset: .identity, phoneAccBias: .zero, watchAccBias: .zero)
        let model = ZeroModel()
        let session = try SmartPoserSession(model: model, armSpan: 1.7, calibration: cal)
        let queue = DispatchQueue(label: "smartposer.test.feed")
        var poses: [Pose] = []
        var errors: [SmartPoserError] = []
        let receiver = WatchLinkReceiver(session: phone, feeding: session, on: queue, onPoses: { poses += $0 }, onError: { errors.append($0) })
        receiver.activate()
        let sender = WatchLinkSender(session: watch)
        sender.activate()
        queue.sync { poses += session.push(uwb: UWBSample(timestamp: 0, distance: 0.5)) }
        for k in 0..<60 {
            if k % 5 == 4 {  // UWB at 5 Hz (a reading held longer than 1 s makes frames stale)
                queue.sync { poses += session.push(uwb: UWBSample(timestamp: Double(k) * 0.04, distance: 0.5)) }
            }
            queue.sync { poses += session.push(phone: DeviceSample(timestamp: Double(k) * 0.04, attitude: id, userAccelerationG: .zero)) }
            sender.send(watchSample(k))  // arrives in batches of 5, up to 160 ms late
        }
        sender.flush()
        queue.sync { poses += session.finish() }
        XCTAssertEqual(receiver.receivedBatches, 12)
        XCTAssertTrue(errors.isEmpty, "\(errors)")
        XCTAssertEqual(session.stats.droppedTotal, 0, "\(session.stats)")
        XCTAssertEqual(poses.count, 60 - Layout.outputLag - session.staleFrames)
        XCTAssertLessThanOrEqual(session.staleFrames, 4, "only the frames before the first batch lack watch data")
        XCTAssertTrue(poses.allSatisfy { abs($0.distance - 0.5) < 1e-12 }, "the held UWB distance reaches the model")
        session.reset()
        XCTAssertEqual(model.resets, 1)
    }
}
#endif
