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
        var got: [DeviceSample] = []
        source.start { got.append($0) }
        XCTAssertEqual(manager.deviceMotionUpdateInterval, 0.04, accuracy: 1e-12)
        XCTAssertEqual(manager.referenceFrame, .xArbitraryZVertical)
        manager.standInDeliver(CMDeviceMotion(timestamp: 1, quaternion: CMQuaternion(), userAcceleration: CMAcceleration()))
        manager.standInDeliver(nil)  // an error update carries no motion: skipped
        XCTAssertEqual(got, [DeviceSample(timestamp: 1, attitude: Quaternion(x: 0, y: 0, z: 0, w: 1), userAccelerationG: .zero)])
        source.stop()
        manager.standInDeliver(CMDeviceMotion(timestamp: 2, quaternion: CMQuaternion(), userAcceleration: CMAcceleration()))
        XCTAssertEqual(got.count, 1, "no samples after stop")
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
        var got: [UWBSample] = []
        let source = UWBSource(clock: { 42.0 }) { got.append($0) }
        XCTAssertTrue(source.session.delegate === source)
        source.session(source.session, didUpdate: [NINearbyObject(distance: 0.5), NINearbyObject(distance: nil)])
        XCTAssertEqual(got, [UWBSample(timestamp: 42, distance: 0.5), UWBSample(timestamp: 42, distance: nil)])
        let token = NIDiscoveryToken(name: "watch")
        source.run(peer: token)
        XCTAssertTrue((source.session.configuration as? NINearbyPeerConfiguration)?.peerDiscoveryToken === token)
        // a nil reading holds the previous distance in the assembler
        var asm = FrameAssembler()
        let id = Quaternion(x: 0, y: 0, z: 0, w: 1)
        _ = try asm.push(uwb: got[0])
        _ = try asm.push(uwb: UWBSample(timestamp: 42.1, distance: nil))
        _ = try asm.push(watch: DeviceSample(timestamp: 42.2, attitude: id, userAccelerationG: .zero))
        let frames = try asm.push(phone: DeviceSample(timestamp: 42.2, attitude: id, userAccelerationG: .zero))
        XCTAssertEqual(frames.first?.distance, 0.5)
    }
}
#endif
