import Foundation
import XCTest

@testable import SmartPoserKit

/// Bad samples become SmartPoserError, never a crash, and every object keeps working afterwards.
final class BadInputTests: XCTestCase {
    let id = Quaternion(x: 0, y: 0, z: 0, w: 1)

    func testAssemblerRejectsBadSamplesAndRecovers() throws {
        var asm = FrameAssembler()
        _ = try asm.push(uwb: UWBSample(timestamp: 0, distance: 0.5))
        _ = try asm.push(watch: DeviceSample(timestamp: 0.01, attitude: id, userAccelerationG: .zero))
        XCTAssertEqual(try asm.push(phone: DeviceSample(timestamp: 0.0, attitude: id, userAccelerationG: .zero)).count, 1)
        XCTAssertThrowsError(try asm.push(phone: DeviceSample(timestamp: 0.0, attitude: id, userAccelerationG: .zero))) { e in
            guard case SmartPoserError.timestampNotIncreasing(stream: "phone", index: 1, _, _) = e else { return XCTFail("\(e)") }
        }
        XCTAssertThrowsError(try asm.push(phone: DeviceSample(timestamp: 0.04, attitude: Quaternion(x: 0, y: 0, z: 0, w: 0), userAccelerationG: .zero))) { e in
            XCTAssertTrue("\(e)".contains("not a unit quaternion"), "\(e)")
        }
        XCTAssertThrowsError(try asm.push(watch: DeviceSample(timestamp: 0.05, attitude: id, userAccelerationG: Vec3(.nan, 0, 0))))
        XCTAssertThrowsError(try asm.push(watch: DeviceSample(timestamp: 0.01, attitude: id, userAccelerationG: .zero)))  // repeated
        XCTAssertThrowsError(try asm.push(uwb: UWBSample(timestamp: 0.2, distance: -1)))
        XCTAssertThrowsError(try asm.push(uwb: UWBSample(timestamp: .infinity, distance: 1)))
        // still usable
        _ = try asm.push(watch: DeviceSample(timestamp: 0.05, attitude: id, userAccelerationG: .zero))
        XCTAssertEqual(try asm.push(phone: DeviceSample(timestamp: 0.04, attitude: id, userAccelerationG: .zero)).count, 1)
        XCTAssertEqual(try asm.push(uwb: UWBSample(timestamp: 0.2, distance: nil)).count, 0)  // nil = no reading
    }

    func testEncoderAndWindowRejectBadValues() throws {
        XCTAssertThrowsError(try FeatureEncoder(armSpan: 0.3))
        XCTAssertThrowsError(try FeatureEncoder(armSpan: .nan))
        let enc = try FeatureEncoder(armSpan: 1.7)
        XCTAssertThrowsError(try enc.encode(phoneRot: Mat3([2, 0, 0, 0, 1, 0, 0, 0, 1]), watchRot: .identity, phoneAcc: .zero, watchAcc: .zero, distance: 1, index: 3)) { e in
            XCTAssertEqual("\(e)", "phone_rot at sample 3: not a rotation matrix (defect 3.0)")
        }
        XCTAssertThrowsError(try enc.encode(phoneRot: .identity, watchRot: .identity, phoneAcc: .zero, watchAcc: .zero, distance: .nan))
        var w = RollingWindow()
        XCTAssertThrowsError(try w.push([Double](repeating: 0, count: 24), timestamp: 0))
        XCTAssertThrowsError(try w.push([Double](repeating: .nan, count: 25), timestamp: 0))
        XCTAssertEqual(w.count, 0, "a refused frame must not enter the window")
    }

    func testRollingWindowWarmupAndLag() throws {
        var w = RollingWindow()
        for n in 0..<200 {
            var frame = [Double](repeating: 0, count: 25)
            frame[0] = Double(n)
            let out = try w.push(frame, timestamp: Double(n) / 25)
            if n < 5 { XCTAssertNil(out); continue }
            XCTAssertEqual(out!.index, n - 5)
            XCTAssertEqual(out!.timestamp, Double(n - 5) / 25)
            XCTAssertEqual(out!.ready, n >= 124)
            let window = Array(w.current)
            XCTAssertEqual(window[124 * 25], Double(n), "newest frame last")
            XCTAssertEqual(window[119 * 25], Double(n - 5), "frame n-5 at index 119")
            XCTAssertEqual(window[0], Double(max(0, n - 124)), "warm-up repeats frame 0")
        }
    }

    struct FakeWindowModel: WindowPoseModel {
        var window = 100
        var outputIndex = 94
        func predict(window: ArraySlice<Double>) throws -> ModelOutput { ([Double](repeating: 0, count: 9), 0) }
    }

    func testSessionRefusesAMismatchingModelAndDropsSamplesItCannotCalibrateFor() throws {
        XCTAssertThrowsError(try SmartPoserSession(model: FakeWindowModel(), armSpan: 1.7)) { e in
            guard case SmartPoserError.modelMismatch = e else { return XCTFail("\(e)") }
        }
        XCTAssertThrowsError(try SmartPoserSession(model: FakeWindowModel(window: 125, outputIndex: 118).streaming(), armSpan: 1.7)) { e in
            guard case SmartPoserError.modelMismatch = e else { return XCTFail("\(e)") }
        }
        XCTAssertThrowsError(try SmartPoserSession(model: FakeWindowModel(window: 125, outputIndex: 119), armSpan: 1.7, upperArm: 0.8))
        let s = try SmartPoserSession(model: FakeWindowModel(window: 125, outputIndex: 119), armSpan: 1.7)
        // live samples without any still or T-pose sample: calibration fails, they are counted and dropped
        XCTAssertEqual(s.push(uwb: UWBSample(timestamp: 0, distance: 0.5)), [])
        XCTAssertEqual(s.push(watch: DeviceSample(timestamp: 0.01, attitude: id, userAccelerationG: .zero)), [])
        XCTAssertEqual(s.push(phone: DeviceSample(timestamp: 0.0, attitude: id, userAccelerationG: .zero)), [])
        XCTAssertNil(s.calibration)
        XCTAssertEqual(s.stats.calibrationsFailed, 1)
        XCTAssertEqual(s.stats.dropped(.calibrationFailed), 3)
        XCTAssertEqual(s.stats.accepted, 0)
        // a bad sample is counted by reason and never throws
        XCTAssertEqual(s.push(phone: DeviceSample(timestamp: .nan, attitude: id, userAccelerationG: .zero)), [])
        XCTAssertEqual(s.push(phone: DeviceSample(timestamp: 1, attitude: Quaternion(x: 0, y: 0, z: 0, w: 1.05), userAccelerationG: .zero)), [])
        XCTAssertEqual(s.push(SampleEvent(kind: "gyro", t: 1)), [])
        XCTAssertEqual(s.stats.dropped, [.calibrationFailed: 3, .badTimestamp: 1, .badQuaternion: 1, .unknownKind: 1])
    }

    func testInjectedStagesAreTheOnesTheSessionRuns() throws {
        struct Recorder: PoseDecoding {
            func decode(joints: [Double], distance: Double, frameIndex: Int, timestamp: Double, ready: Bool) -> Pose {
                Pose(frameIndex: frameIndex, timestamp: timestamp, shoulder: .zero, elbow: .zero, wrist: Vec3(9, 9, 9), distance: distance, ready: ready)
            }
        }
        var strict = FrameAssembler()
        strict.watchStaleLimit = 0.01
        let cal = Calibration(watchAlignment: .identity, globalFromPhoneRef: .identity, phoneOffset: .identity,
                              watchOffset: .identity, phoneAccBias: .zero, watchAccBias: .zero)
        XCTAssertThrowsError(try SmartPoserSession(model: FakeWindowModel(window: 125, outputIndex: 119), armSpan: 1.7,
                                                   encoder: try FeatureEncoder(armSpan: 1.8)), "an encoder of another arm span")
        let s = try SmartPoserSession(model: FakeWindowModel(window: 125, outputIndex: 119), armSpan: 1.7, calibration: cal,
                                      assembler: strict, decoder: Recorder())
        var poses: [Pose] = []
        for k in 0..<20 {
            let t = Double(k) * 0.04
            poses += s.push(uwb: UWBSample(timestamp: t + 0.001, distance: 0.5))
            poses += s.push(watch: DeviceSample(timestamp: t + (k < 10 ? 0.05 : 0.002), attitude: id, userAccelerationG: .zero))
            poses += s.push(phone: DeviceSample(timestamp: t + 0.002, attitude: id, userAccelerationG: .zero))
        }
        poses += s.finish()
        XCTAssertGreaterThan(s.stats.staleFrames, 0, "the injected assembler's 10 ms watch limit")
        XCTAssertFalse(poses.isEmpty)
        XCTAssertTrue(poses.allSatisfy { $0.wrist == Vec3(9, 9, 9) }, "the injected decoder")
    }

    func testWeightsOfAnotherLayoutAreRefused() throws {
        let url = GoldenFixtureTests.dir.appendingPathComponent("weights.json")
        var obj = try JSONSerialization.jsonObject(with: try Data(contentsOf: url)) as! [String: Any]
        var config = obj["config"] as! [String: Any]
        config["window"] = 100
        obj["config"] = config
        let bad = FileManager.default.temporaryDirectory.appendingPathComponent("weights-window100-\(getpid()).json")
        try JSONSerialization.data(withJSONObject: obj).write(to: bad)
        defer { try? FileManager.default.removeItem(at: bad) }
        XCTAssertThrowsError(try ReferencePoseModel(url: bad)) { e in
            guard case SmartPoserError.modelMismatch = e else { return XCTFail("\(e)") }
        }
        XCTAssertThrowsError(try ReferencePoseModel(url: URL(fileURLWithPath: "/nonexistent/weights.json")))
    }
}
