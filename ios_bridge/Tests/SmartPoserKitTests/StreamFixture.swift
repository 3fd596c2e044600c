import Foundation

@testable import SmartPoserKit

/// The streaming fixture that Python writes (feature frames and runtime_ref's streaming outputs).
struct StreamFixture: Decodable {
    struct Output: Decodable {
        var frameIndex: Int
        var jointsSpan: [Double]
        var distanceSpan: Double
        var ready: Bool

        enum CodingKeys: String, CodingKey {
            case frameIndex = "frame_index", jointsSpan = "joints_span", distanceSpan = "distance_span", ready
        }
    }

    var frames: [[Double]]
    var outputs: [Output?]
    var toleranceJoints: Double
    /// The Core ML streaming packages' tolerance (arm spans), by file name (export/config.py, mixed precision).
    var toleranceCoreMLJoints: [String: Double]

    enum CodingKeys: String, CodingKey {
        case frames, outputs, toleranceJoints = "tolerance_joints", toleranceCoreMLJoints = "tolerance_coreml_joints"
    }

    static func load(_ url: URL) throws -> StreamFixture {
        do { return try JSONDecoder().decode(StreamFixture.self, from: try Data(contentsOf: url)) } catch {
            throw SmartPoserError.fixture("\(url.path): \(error)")
        }
    }
}
