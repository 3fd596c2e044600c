import Foundation
import SmartPoserKit

/// What the replay reads: a JSON object with the wearer's `arm_span` (metres) and `events`, the tagged samples
/// in arrival order as the live wire spells them (`SampleEvent`: `type`, `t`, `q`, `a`, `d`, `phase`; the
/// non-finite numbers "nan", "inf", "-inf"). The conformance fixture (`smartposer fixtures
/// DIR`, `conformance.json`) is one; its other keys are ignored.
struct ReplayFixture: Decodable {
    var armSpan: Double
    var events: [SampleEvent]

    enum CodingKeys: String, CodingKey { case armSpan = "arm_span", events }

    /// The fixture at `url`, or `SmartPoserError.fixture` naming the file and what is wrong (a missing key,
    /// a value of the wrong type and where).
    static func load(_ url: URL) throws -> ReplayFixture {
        let data: Data
        do { data = try Data(contentsOf: url) } catch {
            throw SmartPoserError.fixture("\(url.path): cannot read (\(error.localizedDescription))")
        }
        let decoder = JSONDecoder()
        decoder.nonConformingFloatDecodingStrategy = .convertFromString(positiveInfinity: "inf", negativeInfinity: "-inf", nan: "nan")
        do { return try decoder.decode(ReplayFixture.self, from: data) } catch let DecodingError.keyNotFound(key, context) {
            throw SmartPoserError.fixture("\(url.path): missing \"\(key.stringValue)\" at \(Self.path(context))")
        } catch let DecodingError.typeMismatch(_, context), let DecodingError.valueNotFound(_, context) {
            throw SmartPoserError.fixture("\(url.path): \(context.debugDescription) at \(Self.path(context))")
        } catch let DecodingError.dataCorrupted(context) {
            throw SmartPoserError.fixture("\(url.path): not valid JSON (\(context.debugDescription)) at \(Self.path(context))")
        } catch {
            throw SmartPoserError.fixture("\(url.path): \(error)")
        }
    }

    /// `events[12].q` for a decoding context's coding path.
    static func path(_ context: DecodingError.Context) -> String {
        let parts = context.codingPath.map { $0.intValue.map { "[\($0)]" } ?? ".\($0.stringValue)" }
        let joined = parts.joined()
        return joined.isEmpty ? "the top level" : String(joined.drop { $0 == "." })
    }
}
