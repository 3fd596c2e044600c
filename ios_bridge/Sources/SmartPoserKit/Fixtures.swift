import Foundation

/// The streaming fixture that Python writes (feature frames and runtime_ref's streaming outputs); public so
/// the benchmark executable and the tests read one definition.
public struct StreamFixture: Decodable {
    public struct Output: Decodable { public var frame_index: Int; public var joints_span: [Double]; public var distance_span: Double; public var ready: Bool }
    public var frames: [[Double]]
    public var outputs: [Output?]
    public var tolerance_joints: Double

    public static func load(_ url: URL) throws -> StreamFixture {
        do { return try JSONDecoder().decode(StreamFixture.self, from: try Data(contentsOf: url)) } catch {
            throw SmartPoserError.fixture("\(url.path): \(error)")
        }
    }
}
