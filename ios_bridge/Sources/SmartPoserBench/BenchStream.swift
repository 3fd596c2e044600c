import Foundation
import SmartPoserKit

/// The feature frames of the fixtures' `stream.json` (the benchmark needs nothing else from it).
struct BenchStream: Decodable {
    var frames: [[Double]]

    static func load(_ url: URL) throws -> BenchStream {
        do { return try JSONDecoder().decode(BenchStream.self, from: try Data(contentsOf: url)) } catch {
            throw SmartPoserError.fixture("\(url.path): \(error)")
        }
    }
}
