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

    func testSessionNeedsCalibrationAndRefusesMismatchingModel() throws {
        struct Fake: PoseModel {
            var window = 100
            var outputIndex = 94
            func predict(window: ArraySlice<Double>) throws -> (joints: [Double], distance: Double) { ([Double](repeating: 0, count: 9), 0) }
        }
        XCTAssertThrowsError(try SmartPoserSession(model: Fake(), armSpan: 1.7)) { e in
            guard case SmartPoserError.modelMismatch = e else { return XCTFail("\(e)") }
        }
        let s = try SmartPoserSession(model: Fake(window: 125, outputIndex: 119), armSpan: 1.7)
        _ = try s.feed(uwb: UWBSample(timestamp: 0, distance: 0.5))
        _ = try s.feed(watch: DeviceSample(timestamp: 0.01, attitude: id, userAccelerationG: .zero))
        XCTAssertThrowsError(try s.feed(phone: DeviceSample(timestamp: 0.0, attitude: id, userAccelerationG: .zero))) { e in
            XCTAssertEqual(e as? SmartPoserError, .notCalibrated)
        }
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
