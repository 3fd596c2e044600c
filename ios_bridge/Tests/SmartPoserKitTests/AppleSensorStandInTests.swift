// Linux: Core Motion and Nearby Interaction values through the adapters, against the frameworks' stand-ins.
import Foundation
import XCTest

@testable import SmartPoserKit
#if os(Linux)
@testable import AppleStandIns
#endif

#if !canImport(Darwin)
final class CoreMotionStandInTests: XCTestCase {
    func testDeviceMotionBecomesADeviceSampleInTheLayoutsUnitsAndFrames() throws {
        let s = 0.5.squareRoot()
        // 90 degrees about z: the device's x axis points along the reference frame's y axis
        let motion = CMDeviceMotion(timestamp: 12.5, quaternion: CMQuaternion(x: 0, y: 0, z: s, w: s),
                                    userAcceleration: CMAcceleration(x: 0.1, y: -0.2, z: 1.0))
        let sample = DeviceSample(motion: motion)
        XCTAssertEqual(sample.timestamp, 12.5)
        XCTAssertEqual(sample.attitude, Quaternion(x: 0, y: 0, z: s, w: s), "CMQuaternion order x, y, z, w (scalar last)")
        XCTAssertEqual(sample.userAccelerationG, Vec3(0.1, -0.2, 1.0), "kept in g as Core Motion reports it")
        XCTAssertEqual(sample.userAcceleration.z, 9.80665, accuracy: 1e-12, "g -> m/s^2 in DeviceSample.userAcceleration")
        XCTAssertEqual(sample.userAcceleration.x, 0.980665, accuracy: 1e-12)
        let x = sample.attitude.matrix * Vec3(1, 0, 0)
        XCTAssertEqual(x.x, 0, accuracy: 1e-12)
        XCTAssertEqual(x.y, 1, accuracy: 1e-12, "attitude maps device -> reference frame")
    }

    func testMotionSourceRunsAt25HzInTheZVerticalFrame() throws {
        let manager = CMMotionManager()
        let source = MotionSource(manager: manager)
        let received = Locked<[DeviceSample]>([])  // the handler is @Sendable: it runs on Core Motion's queue
        source.start { sample in received.withLock { $0.append(sample) } }
        XCTAssertEqual(manager.deviceMotionUpdateInterval, 0.04, accuracy: 1e-12)
        XCTAssertEqual(manager.referenceFrame, .xArbitraryZVertical)
        manager.standInDeliver(CMDeviceMotion(timestamp: 1, quaternion: CMQuaternion(), userAcceleration: CMAcceleration()))
        manager.standInDeliver(nil)  // an error update carries no motion: skipped
        XCTAssertEqual(received.current, [DeviceSample(timestamp: 1, attitude: Quaternion(x: 0, y: 0, z: 0, w: 1), userAccelerationG: .zero)])
        XCTAssertTrue(source.isRunning)
        source.stop()
        XCTAssertFalse(source.isRunning)
        manager.standInDeliver(CMDeviceMotion(timestamp: 2, quaternion: CMQuaternion(), userAcceleration: CMAcceleration()))
        XCTAssertEqual(received.current.count, 1, "no samples after stop")
    }

    func motion(_ k: Int) -> CMDeviceMotion {
        CMDeviceMotion(timestamp: Double(k) * 0.04, quaternion: CMQuaternion(), userAcceleration: CMAcceleration(x: 0, y: 0, z: Double(k)))
    }

    func testSamplesStreamKeepsTheNewestForASlowConsumerAndCountsTheDropped() async throws {
        let manager = CMMotionManager()
        let source = MotionSource(manager: manager)
        let samples = source.samples
        XCTAssertTrue(source.isRunning, "reading samples starts the updates")
        let n = StreamLimits.sampleBuffer + 40
        for k in 0..<n { manager.standInDeliver(motion(k)) }  // nobody reads yet
        source.stop()
        var got: [DeviceSample] = []
        for await s in samples { got.append(s) }
        XCTAssertEqual(got, (40..<n).map { DeviceSample(motion: motion($0)) }, "the newest \(StreamLimits.sampleBuffer), in order")
        XCTAssertEqual(source.droppedSamples, 40)
    }

    func testSamplesStreamStopsTheUpdatesWhenItsConsumerGoesAway() async throws {
        let manager = CMMotionManager()
        let source = MotionSource(manager: manager)
        let samples = source.samples
        manager.standInDeliver(motion(0))
        let consumer = Task { await samples.reduce(0) { n, _ in n + 1 } }
        XCTAssertTrue(source.isRunning)
        consumer.cancel()
        _ = await consumer.value
        XCTAssertFalse(source.isRunning, "the consumer was cancelled: Core Motion's updates are stopped")
        XCTAssertFalse(manager.isDeviceMotionActive)
    }
}
#endif

#if !canImport(Darwin)
final class NearbyInteractionStandInTests: XCTestCase {
    func testNearbyObjectBecomesAUWBSampleInMetres() throws {
        let d = try XCTUnwrap(UWBSample(object: NINearbyObject(distance: 0.62), timestamp: 3).distance)
        XCTAssertEqual(d, 0.62, accuracy: 1e-6, "Float metres -> Double metres")
        XCTAssertNil(UWBSample(object: NINearbyObject(distance: nil), timestamp: 3).distance, "no distance -> nil (no reading)")
    }

    func testUWBSourceStampsReadingsWithTheMotionClockAndRunsThePeer() throws {
        let received = Locked<[UWBSample]>([])  // the handler is @Sendable: it runs on the delegate queue
        let source = UWBSource(clock: { 42.0 }) { sample in received.withLock { $0.append(sample) } }
        XCTAssertTrue(source.session.delegate === source)
        source.session(source.session, didUpdate: [NINearbyObject(distance: 0.5), NINearbyObject(distance: nil)])
        let got = received.current
        XCTAssertEqual(got, [UWBSample(timestamp: 42, distance: 0.5), UWBSample(timestamp: 42, distance: nil)])
        let token = NIDiscoveryToken(name: "watch")
        source.run(peer: token)
        XCTAssertTrue((source.session.configuration as? NINearbyPeerConfiguration)?.peerDiscoveryToken === token)
        XCTAssertTrue(source.session.standInRunning)
        // a nil reading holds the previous distance in the assembler
        var asm = FrameAssembler()
        let id = Quaternion(x: 0, y: 0, z: 0, w: 1)
        _ = try asm.push(uwb: got[0])
        _ = try asm.push(uwb: UWBSample(timestamp: 42.1, distance: nil))
        _ = try asm.push(watch: DeviceSample(timestamp: 42.2, attitude: id, userAccelerationG: .zero))
        let frames = try asm.push(phone: DeviceSample(timestamp: 42.2, attitude: id, userAccelerationG: .zero))
        XCTAssertEqual(frames.first?.distance, 0.5)
    }

    func testUWBSamplesStreamPausesTheSessionWhenItsConsumerGoesAway() async throws {
        let clock = Locked(0.0)
        let source = UWBSource(clock: { clock.current })
        source.run(peer: NIDiscoveryToken(name: "watch"))
        let samples = source.samples
        for k in 0..<(StreamLimits.sampleBuffer + 3) {
            clock.withLock { $0 = Double(k) * 0.2 }
            source.session(source.session, didUpdate: [NINearbyObject(distance: Float(k % 10) / 10)])
        }
        let consumer = Task { () -> [UWBSample] in
            var got: [UWBSample] = []
            for await s in samples {
                got.append(s)
                if got.count == StreamLimits.sampleBuffer { break }
            }
            return got
        }
        let got = await consumer.value
        XCTAssertEqual(got.first?.timestamp, 3 * 0.2, "the newest kept")
        XCTAssertEqual(source.droppedSamples, 3)
        XCTAssertTrue(source.session.standInRunning, "the stream is still held: still ranging")
        let next = Task { await samples.reduce(0) { n, _ in n + 1 } }
        next.cancel()
        _ = await next.value
        XCTAssertFalse(source.session.standInRunning, "the consumer was cancelled: ranging paused")
    }
}
#endif
