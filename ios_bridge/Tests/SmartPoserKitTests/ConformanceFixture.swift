import Foundation

@testable import SmartPoserKit

/// `conformance.json` (ios_bridge/fixtures.py `conformance_fixture`): one event stream for both live
/// sessions and what runtime_ref's `SmartPoserSession` gives for it. Non-finite numbers are the strings
/// "nan", "inf", "-inf".
struct ConformanceFixture: Decodable {
    struct Limits: Decodable {
        var quaternionNormTolerance, maxAccG, maxDistanceM, maxAbsTimestampS, maxLeadS, maxGapS: Double
        var maxPhaseSamples, maxWaiting: Int

        enum CodingKeys: String, CodingKey {
            case quaternionNormTolerance = "quaternion_norm_tolerance", maxAccG = "max_acc_g", maxDistanceM = "max_distance_m"
            case maxAbsTimestampS = "max_abs_timestamp_s", maxLeadS = "max_lead_s", maxGapS = "max_gap_s"
            case maxPhaseSamples = "max_phase_samples", maxWaiting = "max_waiting"
        }
    }

    /// One event and, for an injected bad sample, the reason it is dropped for at once.
    struct Event: Decodable {
        var sample: SampleEvent
        var expect: String?

        enum CodingKeys: String, CodingKey { case expect }

        init(from decoder: Decoder) throws {
            sample = try SampleEvent(from: decoder)
            expect = try decoder.container(keyedBy: CodingKeys.self).decodeIfPresent(String.self, forKey: .expect)
        }
    }

    /// runtime_ref's `SessionStats.to_dict()`.
    struct Stats: Decodable {
        var accepted: Int
        var dropped: [String: Int]
        var staleFrames, refusedFrames, calibrationsFailed, poses: Int
        var afterEvent: Int?

        enum CodingKeys: String, CodingKey {
            case accepted, dropped, staleFrames = "stale_frames", refusedFrames = "refused_frames"
            case calibrationsFailed = "calibrations_failed", poses, afterEvent = "after_event"
        }
    }

    struct ExpectedPose: Decodable {
        var frameIndex: Int
        var timestamp: Double
        var ready: Bool
        var jointsM: [Double]
        var distanceM: Double

        enum CodingKeys: String, CodingKey {
            case frameIndex = "frame_index", timestamp, ready, jointsM = "joints_m", distanceM = "distance_m"
        }
    }

    var armSpan: Double
    var limits: Limits
    var dropReasons: [String]
    var events: [Event]
    var expected: Stats
    /// runtime_ref's `stats.calibration_outliers`: the samples calibration left out, by phase and device.
    var calibrationOutliers: [String: Int]
    var checkpoints: [Stats]
    var poses: [ExpectedPose]
    var toleranceJointsM: Double

    enum CodingKeys: String, CodingKey {
        case armSpan = "arm_span", limits, dropReasons = "drop_reasons", events, expected, checkpoints, poses
        case calibrationOutliers = "calibration_outliers"
        case toleranceJointsM = "tolerance_joints_m"
    }

    static func load(_ url: URL) throws -> ConformanceFixture {
        let decoder = JSONDecoder()
        decoder.nonConformingFloatDecodingStrategy = .convertFromString(positiveInfinity: "inf", negativeInfinity: "-inf", nan: "nan")
        do { return try decoder.decode(ConformanceFixture.self, from: try Data(contentsOf: url)) } catch {
            throw SmartPoserError.fixture("\(url.path): \(error)")
        }
    }
}

extension SessionStats {
    /// The counters keyed as runtime_ref spells them, for comparison with the fixture.
    var fixtureDropped: [String: Int] { Dictionary(uniqueKeysWithValues: dropped.filter { $0.value != 0 }.map { ($0.key.rawValue, $0.value) }) }
}
