import Foundation
import XCTest

@testable import SmartPoserKit

/// A failed calibration is not final (runtime_ref/live_session.py): the failed phase's samples are
/// forgotten, live samples are dropped until a calibration phase is repeated, then calibration runs again.
final class SessionRecoveryTests: XCTestCase {
    let id = Quaternion(x: 0, y: 0, z: 0, w: 1)

    func session() throws -> SmartPoserSession {
        try SmartPoserSession(model: BadInputTests.FakeWindowModel(window: 125, outputIndex: 119), armSpan: 1.7)
    }

    /// A live phone and watch sample (and a UWB reading) at `t`.
    func pushLive(_ s: SmartPoserSession, _ t: Double) {
        s.push(uwb: UWBSample(timestamp: t, distance: 0.5))
        s.push(watch: DeviceSample(timestamp: t + 0.01, attitude: id, userAccelerationG: .zero))
        s.push(phone: DeviceSample(timestamp: t + 0.02, attitude: id, userAccelerationG: .zero))
    }

    func testTheSessionRecoversWhenTheMissingTposeIsDone() throws {
        let samples = CalibrationSamples()
        let s = try session()
        samples.push(.still, into: s)
        pushLive(s, 10)  // no T-pose yet
        XCTAssertNil(s.calibration)
        XCTAssertEqual(s.stats.calibrationsFailed, 1)
        XCTAssertEqual(s.stats.calibrationError?.calibrationPhase, .tpose)
        XCTAssertTrue(s.stats.calibrationError?.description.contains("T-pose") ?? false)
        XCTAssertEqual(s.stats.dropped(.calibrationFailed), 3)
        pushLive(s, 10.04)  // until a phase is repeated, live samples are dropped without another attempt
        XCTAssertEqual(s.stats.calibrationsFailed, 1)
        XCTAssertEqual(s.stats.dropped(.calibrationFailed), 6)
        samples.push(.tpose, into: s)  // the still samples are kept: only the T-pose is needed
        pushLive(s, 10.08)
        XCTAssertEqual(s.calibration, try samples.calibrate())
        XCTAssertNil(s.stats.calibrationError)
        XCTAssertEqual(s.stats.calibrationsFailed, 1)
        XCTAssertEqual(s.stats.dropped, [.calibrationFailed: 6])
        XCTAssertEqual(s.stats.accepted, 4 * samples.stillPhone.count + 3)
    }

    func testAFailedStillPhaseIsForgottenAndRepeatedAlone() throws {
        let clean = CalibrationSamples()
        var moved = clean
        moved.stillPhone = CalibrationSamples.turning(clean.stillPhone, Array(0..<20), degrees: 12)
        let s = try session()
        moved.push(.still, into: s)
        moved.push(.tpose, into: s)
        pushLive(s, 10)
        XCTAssertNil(s.calibration)
        XCTAssertEqual(s.stats.calibrationError?.calibrationPhase, .still)
        XCTAssertTrue(s.stats.calibrationError?.description.contains("side-by-side") ?? false)
        clean.push(.still, into: s)  // the user repeats the side-by-side phase only
        pushLive(s, 10.04)
        XCTAssertEqual(s.calibration, try clean.calibrate(), "the moved still samples forgotten, the T-pose kept")
        XCTAssertEqual(s.stats.calibrationsFailed, 1)
        XCTAssertEqual(s.stats.dropped(.calibrationFailed), 3)
        XCTAssertEqual(s.stats.accepted + s.stats.droppedTotal, 6 * clean.stillPhone.count + 6)
    }

    func testAFailureAfterARepeatCountsAgain() throws {
        let samples = CalibrationSamples()
        let s = try session()
        pushLive(s, 10)  // nothing at all: both phases missing, the still phase named first
        XCTAssertEqual(s.stats.calibrationError?.calibrationPhase, .still)
        samples.push(.still, into: s)
        pushLive(s, 10.04)  // the T-pose still missing: a second failure
        XCTAssertEqual(s.stats.calibrationsFailed, 2)
        XCTAssertEqual(s.stats.calibrationError?.calibrationPhase, .tpose)
        samples.push(.tpose, into: s)
        pushLive(s, 10.08)
        XCTAssertNotNil(s.calibration)
        XCTAssertEqual(s.stats.calibrationsFailed, 2)
        XCTAssertEqual(s.stats.dropped(.calibrationFailed), 6)
    }

    func testOneStillOutlierDoesNotFailTheSessionsCalibration() throws {
        var samples = CalibrationSamples()
        samples.stillPhone = CalibrationSamples.turning(samples.stillPhone, [12], degrees: 8)
        samples.tposeWatch = CalibrationSamples.turning(samples.tposeWatch, [5], degrees: 30)
        let s = try session()
        samples.push(.still, into: s)
        samples.push(.tpose, into: s)
        pushLive(s, 10)
        XCTAssertEqual(s.calibration, try samples.calibrate())
        XCTAssertEqual(s.stats.calibrationsFailed, 0)
        XCTAssertNil(s.stats.calibrationError)
        XCTAssertEqual(s.stats.calibrationOutliers, CalibrationOutliers(stillPhone: 1, tposeWatch: 1))
        XCTAssertEqual(s.stats.dropped, [:])
    }
}
