import Foundation
import XCTest

@testable import SmartPoserKit

/// The outlier rules of runtime_ref/calibration.py ("Outliers"): one bad sample is left out and cannot
/// fail a calibration; a phase fails, naming itself, only when too few of its samples are left.
final class CalibrationOutlierTests: XCTestCase {
    func testOneStillSampleTurnedMoreThanTheSpreadIsLeftOut() throws {
        let clean = CalibrationSamples()
        var spoiled = clean
        spoiled.stillPhone = CalibrationSamples.turning(clean.stillPhone, [20], degrees: 8)  // > maxStillSpreadDegrees
        var removed = clean
        removed.stillPhone.remove(at: 20)
        var outliers = CalibrationOutliers()
        let cal = try spoiled.calibrate(outliers: &outliers)
        XCTAssertEqual(outliers, CalibrationOutliers(stillPhone: 1))
        XCTAssertEqual(outliers.byKey, ["still_phone": 1])
        XCTAssertEqual(cal, try removed.calibrate(), "the means are the inliers'")
        XCTAssertNotEqual(cal, try clean.calibrate())
    }

    func testOneStillSampleAcceleratedIsLeftOut() throws {
        let clean = CalibrationSamples()
        var spoiled = clean
        spoiled.stillWatch[7].userAccelerationG = spoiled.stillWatch[7].userAccelerationG + Vec3(0.5, 0, 0)
        var removed = clean
        removed.stillWatch.remove(at: 7)
        var outliers = CalibrationOutliers()
        let cal = try spoiled.calibrate(outliers: &outliers)
        XCTAssertEqual(outliers, CalibrationOutliers(stillWatch: 1))
        XCTAssertEqual(cal, try removed.calibrate())
        XCTAssertEqual(cal.watchAccBias, try removed.calibrate().watchAccBias)
    }

    func testOneTposeSampleFarFromTheOthersIsLeftOut() throws {
        let clean = CalibrationSamples()
        var spoiled = clean
        // beyond maxTposeOutlierDegrees: left out
        spoiled.tposeWatch = CalibrationSamples.turning(clean.tposeWatch, [30], degrees: 30)
        spoiled.tposePhone = CalibrationSamples.turning(clean.tposePhone, [3], degrees: 12)  // within 15 deg: kept
        var removed = spoiled
        removed.tposeWatch.remove(at: 30)
        var outliers = CalibrationOutliers()
        XCTAssertEqual(try spoiled.calibrate(outliers: &outliers), try removed.calibrate())
        XCTAssertEqual(outliers, CalibrationOutliers(tposeWatch: 1))
        XCTAssertEqual(outliers.total, 1)
    }

    func testAPhaseWhoseDeviceMovedFailsNamingIt() throws {
        var moved = CalibrationSamples()
        // 9 of 40 turned: fewer than 80 % kept
        moved.stillWatch = CalibrationSamples.turning(moved.stillWatch, Array(0..<9), degrees: 10)
        var outliers = CalibrationOutliers(tposePhone: 7)
        XCTAssertThrowsError(try moved.calibrate(outliers: &outliers)) { e in
            XCTAssertEqual((e as? SmartPoserError)?.calibrationPhase, .still, "\(e)")
            XCTAssertTrue("\(e)".contains("watch: moved during the side-by-side phase (9 of 40 samples"), "\(e)")
        }
        XCTAssertEqual(outliers, CalibrationOutliers(tposePhone: 7), "set only when calibration succeeds")
        var eight = CalibrationSamples()
        // 32 of 40 kept: enough
        eight.stillWatch = CalibrationSamples.turning(eight.stillWatch, Array(0..<8), degrees: 10)
        XCTAssertNoThrow(try eight.calibrate(outliers: &outliers))
        XCTAssertEqual(outliers, CalibrationOutliers(stillWatch: 8))

        var shaky = CalibrationSamples()
        for i in 0..<10 { shaky.stillPhone[i].userAccelerationG = Vec3(0, 0.3, 0) }
        XCTAssertThrowsError(try shaky.calibrate()) { e in
            XCTAssertEqual((e as? SmartPoserError)?.calibrationPhase, .still)
            XCTAssertTrue("\(e)".contains("accelerated more than 0.2 g"), "\(e)")
        }
        var swinging = CalibrationSamples()
        swinging.tposePhone = CalibrationSamples.turning(swinging.tposePhone, Array(0..<20), degrees: 40)
        XCTAssertThrowsError(try swinging.calibrate()) { e in
            XCTAssertEqual((e as? SmartPoserError)?.calibrationPhase, .tpose)
            XCTAssertTrue("\(e)".contains("T-pose phase"), "\(e)")
        }
    }

    func testTooFewSamplesOrAVerticalForearmFailTheirPhase() throws {
        var few = CalibrationSamples()
        few.tposeWatch = Array(few.tposeWatch.prefix(Calibration.minSamples - 1))
        XCTAssertThrowsError(try few.calibrate()) { e in
            XCTAssertEqual(e as? SmartPoserError,
                           .calibration(phase: .tpose, reason: "watch: 9 samples in the T-pose phase, need >= 10"))
        }
        few = CalibrationSamples()
        few.stillPhone = []
        XCTAssertThrowsError(try few.calibrate()) { e in
            XCTAssertEqual((e as? SmartPoserError)?.calibrationPhase, .still)
        }
        var vertical = CalibrationSamples()
        let down = Quaternion(x: 0, y: sin(Double.pi / 4), z: 0, w: cos(Double.pi / 4))  // x axis turned to -z
        for i in vertical.tposeWatch.indices { vertical.tposeWatch[i].attitude = down }
        XCTAssertThrowsError(try vertical.calibrate()) { e in
            XCTAssertEqual((e as? SmartPoserError)?.calibrationPhase, .tpose)
            XCTAssertTrue("\(e)".contains("forearm is not horizontal"), "\(e)")
        }
        XCTAssertNil(SmartPoserError.fixture("x").calibrationPhase)
    }
}
