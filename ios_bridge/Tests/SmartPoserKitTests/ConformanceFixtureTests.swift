import Foundation
import XCTest

@testable import SmartPoserKit

/// The Swift `SmartPoserSession` on the conformance fixture that runtime_ref's `SmartPoserSession` wrote
/// (`smartposer fixtures DIR`): the same accepted and dropped counts by reason, the
/// same counters along the way, and the same poses to the fixture's tolerance. Its Python twin is
/// tests/ios_bridge/test_conformance.py.
final class ConformanceFixtureTests: XCTestCase {
    func fixture() throws -> ConformanceFixture { try Self.fixture() }

    /// The fixture, or a failure naming the command that writes it.
    static func fixture() throws -> ConformanceFixture {
        let url = GoldenFixtureTests.dir.appendingPathComponent("conformance.json")
        guard FileManager.default.fileExists(atPath: url.path) else {
            XCTFail("missing fixture \(url.path): run `smartposer fixtures \(GoldenFixtureTests.dir.path)` first")
            throw SmartPoserError.fixture("missing conformance.json")
        }
        return try ConformanceFixture.load(url)
    }

    func testLimitsAreRuntimeRefs() throws {
        let l = try fixture().limits
        XCTAssertEqual(Layout.quaternionNormTolerance, l.quaternionNormTolerance)
        XCTAssertEqual(SessionLimits.maxAccelerationG, l.maxAccG)
        XCTAssertEqual(SessionLimits.maxDistance, l.maxDistanceM)
        XCTAssertEqual(SessionLimits.maxAbsTimestamp, l.maxAbsTimestampS)
        XCTAssertEqual(SessionLimits.maxLead, l.maxLeadS)
        XCTAssertEqual(SessionLimits.maxGap, l.maxGapS)
        XCTAssertEqual(SessionLimits.maxPhaseSamples, l.maxPhaseSamples)
        XCTAssertEqual(SessionLimits.maxWaiting, l.maxWaiting)
    }

    func testDropReasonsAreRuntimeRefs() throws {
        XCTAssertEqual(Set(DropReason.allCases.map(\.rawValue)), Set(try fixture().dropReasons))
    }

    func testSessionAgreesWithRuntimeRefOnTheConformanceStream() throws {
        let fx = try fixture()
        let model = try ReferencePoseModel(url: GoldenFixtureTests.dir.appendingPathComponent("weights.json"))
        let session = try SmartPoserSession(model: model, armSpan: fx.armSpan)
        var poses: [Pose] = []
        var checkpoints = fx.checkpoints[...]
        for (k, e) in fx.events.enumerated() {
            let before = session.stats
            poses += session.push(e.sample)
            if let reason = e.expect {
                let r = try XCTUnwrap(DropReason(rawValue: reason), "unknown reason \(reason)")
                XCTAssertEqual(session.stats.dropped(r), before.dropped(r) + 1, "event \(k) (\(e.sample)) must be dropped as \(reason)")
            }
            if let c = checkpoints.first, c.afterEvent == k {
                checkpoints.removeFirst()
                assertStats(session.stats, c, "after event \(k)")
            }
        }
        poses += session.finish()
        assertStats(session.stats, fx.expected, "at the end")
        XCTAssertEqual(session.stats.calibrationOutliers.byKey, fx.calibrationOutliers, "calibration outliers left out")
        XCTAssertFalse(fx.calibrationOutliers.isEmpty, "the fixture must exercise the outlier rules")
        XCTAssertGreaterThan(fx.expected.calibrationsFailed, 0, "the fixture must exercise a failed calibration's recovery")
        XCTAssertNil(session.stats.calibrationError, "calibration recovered")
        XCTAssertEqual(session.stats.accepted + session.stats.droppedTotal, fx.events.count, "every sample counted once")
        for reason in DropReason.allCases {
            XCTAssertGreaterThan(session.stats.dropped(reason), 0, "the fixture must exercise \(reason.rawValue)")
        }
        XCTAssertEqual(poses.count, fx.poses.count)
        var worst = 0.0
        for (p, w) in zip(poses, fx.poses) {
            XCTAssertEqual(p.frameIndex, w.frameIndex)
            XCTAssertEqual(p.timestamp, w.timestamp)
            XCTAssertEqual(p.ready, w.ready, "frame \(w.frameIndex)")
            let got = p.shoulder.array + p.elbow.array + p.wrist.array
            worst = max(worst, zip(got, w.jointsM).map { abs($0 - $1) }.max()!, abs(p.distance - w.distanceM))
        }
        XCTAssertLessThanOrEqual(worst, fx.toleranceJointsM, "Swift session vs runtime_ref: \(worst) m")
        XCTAssertTrue(poses.contains { $0.ready } && poses.contains { !$0.ready }, "warm-ups and restarts are part of the stream")
    }

    func assertStats(_ got: SessionStats, _ want: ConformanceFixture.Stats, _ when: String, file: StaticString = #filePath, line: UInt = #line) {
        Self.assertStats(got, want, when, file: file, line: line)
    }

    static func assertStats(_ got: SessionStats, _ want: ConformanceFixture.Stats, _ when: String, file: StaticString = #filePath, line: UInt = #line) {
        XCTAssertEqual(got.accepted, want.accepted, "accepted \(when)", file: file, line: line)
        XCTAssertEqual(got.fixtureDropped, want.dropped.filter { $0.value != 0 }, "dropped \(when)", file: file, line: line)
        XCTAssertEqual(got.staleFrames, want.staleFrames, "stale frames \(when)", file: file, line: line)
        XCTAssertEqual(got.refusedFrames, want.refusedFrames, "refused frames \(when)", file: file, line: line)
        XCTAssertEqual(got.calibrationsFailed, want.calibrationsFailed, "failed calibrations \(when)", file: file, line: line)
        XCTAssertEqual(got.poses, want.poses, "poses \(when)", file: file, line: line)
    }
}
