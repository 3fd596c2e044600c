import Foundation
import XCTest

@testable import SmartPoserKit

/// Replays the golden fixtures that `smartposer fixtures DIR` writes (CI writes them to
/// .build/smartposer-fixtures; SMARTPOSER_FIXTURES overrides). Missing fixtures fail, never skip.
final class GoldenFixtureTests: XCTestCase {
    static var dir: URL {
        if let env = ProcessInfo.processInfo.environment["SMARTPOSER_FIXTURES"] { return URL(fileURLWithPath: env) }
        let root = URL(fileURLWithPath: #filePath).deletingLastPathComponent().deletingLastPathComponent()
            .deletingLastPathComponent().deletingLastPathComponent()
        return root.appendingPathComponent(".build/smartposer-fixtures")
    }

    func json(_ name: String) throws -> [String: Any] {
        let url = Self.dir.appendingPathComponent(name)
        guard FileManager.default.fileExists(atPath: url.path) else {
            XCTFail("missing fixture \(url.path): run `smartposer fixtures \(Self.dir.path)` first")
            throw SmartPoserError.fixture("missing \(name)")
        }
        return try JSONSerialization.jsonObject(with: try Data(contentsOf: url)) as! [String: Any]
    }

    static func sample(_ d: [String: Any]) -> DeviceSample {
        let q = d["attitude"] as! [String: Double], a = d["userAccelerationG"] as! [String: Double]
        return DeviceSample(timestamp: d["timestamp"] as! Double, attitude: Quaternion(x: q["x"]!, y: q["y"]!, z: q["z"]!, w: q["w"]!),
                            userAccelerationG: Vec3(a["x"]!, a["y"]!, a["z"]!))
    }

    /// Feed a fixture's raw events (in arrival order) to three handlers, collecting what they return.
    static func replay<T>(_ events: Any?, phone: (DeviceSample) throws -> [T], watch: (DeviceSample) throws -> [T],
                          uwb: (UWBSample) throws -> [T]) throws -> [T] {
        var out: [T] = []
        for e in events as! [[String: Any]] {
            switch e["kind"] as! String {
            case "phone": out += try phone(sample(e))
            case "watch": out += try watch(sample(e))
            default: out += try uwb(UWBSample(timestamp: e["timestamp"] as! Double, distance: e["distance"] as? Double))
            }
        }
        return out
    }

    func calibrationFromFixture() throws -> (Calibration, [String: Any]) {
        let c = try json("calibration.json")
        func s(_ k: String) -> [DeviceSample] { (c[k] as! [[String: Any]]).map(Self.sample) }
        let cal = try Calibration.calibrate(stillPhone: s("still_phone"), stillWatch: s("still_watch"),
                                            tposePhone: s("tpose_phone"), tposeWatch: s("tpose_watch"))
        return (cal, c)
    }

    func testCalibrationMatchesPython() throws {
        let (cal, c) = try calibrationFromFixture()
        let e = c["expected"] as! [String: [Double]]
        let tol = c["tolerance"] as! Double
        let got: [String: [Double]] = [
            "watchAlignment": cal.watchAlignment.m, "globalFromPhoneRef": cal.globalFromPhoneRef.m,
            "phoneOffset": cal.phoneOffset.m, "watchOffset": cal.watchOffset.m,
            "phoneAccBias": cal.phoneAccBias.array, "watchAccBias": cal.watchAccBias.array,
        ]
        for (k, v) in got {
            let worst = zip(v, e[k]!).map { abs($0 - $1) }.max()!
            XCTAssertLessThanOrEqual(worst, tol, "\(k) differs from runtime_ref by \(worst)")
        }
        // Codable: an app calibrates once and reuses it
        let back = try JSONDecoder().decode(Calibration.self, from: try JSONEncoder().encode(cal))
        XCTAssertEqual(back, cal)
    }

    func testFeaturesMatchPython() throws {
        let f = try json("features.json")
        let enc = try FeatureEncoder(armSpan: f["arm_span"] as! Double)
        let tol = f["tolerance"] as! Double
        let cases = f["cases"] as! [[String: Any]]
        XCTAssertGreaterThan(cases.count, 5)
        for (i, c) in cases.enumerated() {
            func v(_ k: String) -> Vec3 { let a = c[k] as! [Double]; return Vec3(a[0], a[1], a[2]) }
            let got = try enc.encode(phoneRot: Mat3(c["phone_rot"] as! [Double]), watchRot: Mat3(c["watch_rot"] as! [Double]),
                                     phoneAcc: v("phone_acc"), watchAcc: v("watch_acc"), distance: c["distance"] as! Double)
            let want = c["features"] as! [Double]
            let worst = zip(got, want).map { abs($0 - $1) }.max()!
            XCTAssertLessThanOrEqual(worst, tol, "case \(i): features differ by \(worst)")
        }
    }

    func testAssemblerDecisionsAreExact() throws {
        let a = try json("assembler.json")
        var asm = FrameAssembler()
        var frames = try Self.replay(a["events"], phone: { try asm.push(phone: $0) }, watch: { try asm.push(watch: $0) },
                                     uwb: { try asm.push(uwb: $0) })
        frames += asm.flush()
        let want = a["frames"] as! [[String: Any]]
        XCTAssertEqual(frames.count, want.count)
        var staleWatch = 0, staleUWB = 0
        for (f, w) in zip(frames, want) {
            XCTAssertEqual(f.t, w["t"] as! Double)
            XCTAssertEqual(f.watchStale, w["watch_stale"] as! Bool, "watch staleness at t=\(f.t)")
            XCTAssertEqual(f.uwbStale, w["uwb_stale"] as! Bool, "uwb staleness at t=\(f.t)")
            if let dt = w["watch_dt"] as? Double { XCTAssertEqual(f.watchDt, dt, accuracy: 1e-12, "nearest watch sample at t=\(f.t)") }
            if let d = w["distance"] as? Double { XCTAssertEqual(f.distance, d, "held UWB at t=\(f.t)") } else { XCTAssertTrue(f.distance.isNaN) }
            if let age = w["uwb_age"] as? Double { XCTAssertEqual(f.uwbAge, age, accuracy: 1e-12) }
            staleWatch += f.watchStale ? 1 : 0
            staleUWB += f.uwbStale ? 1 : 0
        }
        XCTAssertGreaterThan(staleWatch, 0, "the fixture's watch gap must make stale frames")
        XCTAssertGreaterThan(staleUWB, 0, "the fixture's UWB silence must make stale frames")
    }

    func testReferenceModelStreamsLikeRuntimeRef() throws {
        let model = try ReferencePoseModel(url: Self.dir.appendingPathComponent("weights.json"))
        let s = try StreamFixture.load(Self.dir.appendingPathComponent("stream.json"))
        var rolling = RollingWindow()
        var worst = 0.0
        for (n, (frame, want)) in zip(s.frames, s.outputs).enumerated() {
            let out = try rolling.push(frame, timestamp: Double(n))
            XCTAssertEqual(out == nil, want == nil, "push \(n): warm-up differs")
            guard let o = out, let w = want else { continue }
            XCTAssertEqual(o.index, w.frameIndex)
            XCTAssertEqual(o.ready, w.ready, "push \(n)")
            XCTAssertEqual(o.timestamp, Double(w.frameIndex))
            let (joints, distance) = try model.predict(window: rolling.current)
            worst = max(worst, zip(joints, w.jointsSpan).map { abs($0 - $1) }.max()!, abs(distance - w.distanceSpan))
        }
        XCTAssertLessThanOrEqual(worst, s.toleranceJoints, "Swift reference model vs runtime_ref: \(worst) arm spans")
        XCTAssertEqual(s.outputs.compactMap { $0 }.count, s.frames.count - Layout.outputLag)
    }

    func testSessionEndToEnd() throws {
        let j = try json("session.json")
        let (cal, _) = try calibrationFromFixture()
        let model = try ReferencePoseModel(url: Self.dir.appendingPathComponent("weights.json"))
        let session = try SmartPoserSession(model: model, armSpan: j["arm_span"] as! Double, calibration: cal)
        var poses = try Self.replay(j["events"], phone: { session.push(phone: $0) }, watch: { session.push(watch: $0) },
                                    uwb: { session.push(uwb: $0) })
        poses += session.finish()
        XCTAssertEqual(session.stats.droppedTotal, 0, "\(session.stats)")
        let want = j["poses"] as! [[String: Any]]
        let tol = j["tolerance_joints_m"] as! Double
        XCTAssertEqual(poses.count, want.count)
        var worst = 0.0
        for (p, w) in zip(poses, want) {
            XCTAssertEqual(p.timestamp, w["frame_timestamp"] as! Double)
            XCTAssertEqual(p.ready, w["ready"] as! Bool)
            let got = p.shoulder.array + p.elbow.array + p.wrist.array
            worst = max(worst, zip(got, w["joints_m"] as! [Double]).map { abs($0 - $1) }.max()!)
        }
        XCTAssertLessThanOrEqual(worst, tol, "session poses vs runtime_ref: \(worst) m")
    }
}
