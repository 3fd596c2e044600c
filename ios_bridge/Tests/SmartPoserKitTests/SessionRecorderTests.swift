import Foundation
import XCTest

@testable import SmartPoserKit

/// `SessionRecorder` writes the session-log format of runtime_ref/session_log.py, byte for byte the file Python's
/// tests read (tests/ios_bridge/swift_session_log.jsonl); `SessionLogReader` reads it back and reads the log
/// Python writes (`session_log.jsonl`, ios_bridge/fixtures.py).
final class SessionRecorderTests: XCTestCase {
    static let repoRoot = URL(fileURLWithPath: #filePath).deletingLastPathComponent().deletingLastPathComponent()
        .deletingLastPathComponent().deletingLastPathComponent()
    static let start = Date(timeIntervalSince1970: 1738318923)

    func tempDir() throws -> URL {
        let dir = FileManager.default.temporaryDirectory.appendingPathComponent("recorder-\(UUID().uuidString)")
        try FileManager.default.createDirectory(at: dir, withIntermediateDirectories: true)
        return dir
    }

    func fixedSession(_ dir: URL) throws -> SessionRecorder {
        var clock = [100.5, 100.625, 100.75, 100.875].makeIterator()
        let rec = try SessionRecorder(armSpan: 1.75, directory: dir, wearer: "swift-fixture", startDate: Self.start,
                                      clock: { clock.next() ?? 0 })
        try rec.record(phone: PhoneSample(timestamp: 100.0, attitude: Quaternion(x: 0, y: 0, z: 0, w: 1), userAccelerationG: Vec3(0, 0, 0.01)), phase: .still)
        let h = 0.7071067811865476
        try rec.record(watch: WatchSample(timestamp: 100.01, attitude: Quaternion(x: 0, y: 0, z: h, w: h), userAccelerationG: Vec3(0.02, 0, 0)), phase: .tpose)
        try rec.record(uwb: UWBSample(timestamp: 100.02, distance: nil))
        try rec.record(uwb: UWBSample(timestamp: 100.03, distance: 0.62))
        rec.finish()
        return rec
    }

    func testTheRecorderWritesTheFilePythonReads() throws {
        let dir = try tempDir()
        let rec = try fixedSession(dir)
        XCTAssertEqual(rec.url.lastPathComponent, "session-20250131T102203Z-1.jsonl")
        let expected = try Data(contentsOf: Self.repoRoot.appendingPathComponent("tests/ios_bridge/swift_session_log.jsonl"))
        XCTAssertEqual(String(decoding: try Data(contentsOf: rec.url), as: UTF8.self), String(decoding: expected, as: UTF8.self))
        let again = try fixedSession(dir)  // the same second: a new file, the first untouched
        XCTAssertEqual(again.url.lastPathComponent, "session-20250131T102203Z-2.jsonl")
        XCTAssertEqual(try Data(contentsOf: rec.url), expected)
        let log = try SessionLogReader.read(rec.url)
        XCTAssertTrue(log.complete)
        XCTAssertEqual(log.dropped, [:])
        XCTAssertEqual([log.phone.count, log.watch.count, log.uwb.count], [1, 1, 2])
        XCTAssertEqual(log.phone[0].phase, .still)
        XCTAssertEqual(log.watch[0].rx, 100.625)
        XCTAssertNil(log.uwb[0].sample.distance)
        XCTAssertEqual(log.uwb[1].sample.distance, 0.62)
    }

    func testTheSizeLimitKeepsTheEndLine() throws {
        let rec = try SessionRecorder(armSpan: 1.7, directory: try tempDir(), maxBytes: 2000, clock: { 1.0 })
        for k in 0..<100 {
            try rec.record(phone: PhoneSample(timestamp: Double(k) * 0.04, attitude: Quaternion(x: 0, y: 0, z: 0, w: 1), userAccelerationG: Vec3(0, 0, 0)))
        }
        rec.finish()
        XCTAssertGreaterThan(rec.overLimit, 0)
        let log = try SessionLogReader.read(rec.url)
        XCTAssertTrue(log.complete)
        XCTAssertEqual(log.phone.count, rec.samples)
        XCTAssertLessThanOrEqual(try Data(contentsOf: rec.url).count, 2000)
    }

    func testBadLinesAreCountedAndACutFileIsIncomplete() throws {
        let dir = try tempDir()
        let rec = try fixedSession(dir)
        var text = try String(contentsOf: rec.url, encoding: .utf8)
        text = text.replacingOccurrences(of: "{\"type\":\"uwb\",\"t\":100.02", with: "not json\n{\"type\":\"phone\",\"t\":true}\n{\"type\":\"uwb\",\"t\":100.02")
        let bad = dir.appendingPathComponent("bad.jsonl")
        try Data(text.utf8).write(to: bad)
        let log = try SessionLogReader.read(bad)
        XCTAssertEqual(log.dropped.values.reduce(0, +), 2)
        XCTAssertEqual(log.uwb.count, 2)
        let cut = dir.appendingPathComponent("cut.jsonl")
        try Data(text.utf8.prefix(text.utf8.count - 10)).write(to: cut)
        XCTAssertFalse(try SessionLogReader.read(cut).complete)
        let notALog = dir.appendingPathComponent("other.jsonl")
        try Data("{\"format\":\"smartposer-recording\"}\n".utf8).write(to: notALog)
        XCTAssertThrowsError(try SessionLogReader.read(notALog))
    }

    func testTheReaderReadsPythonsLog() throws {
        let specURL = GoldenFixtureTests.dir.appendingPathComponent("session_log.json")
        guard FileManager.default.fileExists(atPath: specURL.path) else {
            return XCTFail("missing fixture \(specURL.path): run `smartposer fixtures \(GoldenFixtureTests.dir.path)` first")
        }
        let spec = try JSONSerialization.jsonObject(with: Data(contentsOf: specURL)) as! [String: Any]
        let log = try SessionLogReader.read(GoldenFixtureTests.dir.appendingPathComponent(spec["file"] as! String))
        XCTAssertTrue(log.complete)
        XCTAssertEqual(log.dropped, [:])
        XCTAssertEqual(log.phone.count, spec["phone"] as? Int)
        XCTAssertEqual(log.watch.count, spec["watch"] as? Int)
        XCTAssertEqual(log.uwb.count, spec["uwb"] as? Int)
        XCTAssertEqual(log.uwb.filter { $0.sample.distance == nil }.count, spec["uwb_missing"] as? Int)
        XCTAssertEqual(log.armSpan, spec["arm_span"] as? Double)
        let first = spec["first_phone"] as! [String: Any]
        // to 1e-12: Foundation's two JSON parsers on Linux may round the same text 1 ulp apart
        XCTAssertEqual(log.phone[0].sample.timestamp, first["t"] as! Double, accuracy: 1e-12)
        XCTAssertEqual(log.phone[0].rx, first["rx"] as! Double, accuracy: 1e-12)
        XCTAssertEqual(log.phone[0].phase.rawValue, first["phase"] as? String)
        let q = first["q"] as! [Double]
        XCTAssertEqual(log.phone[0].sample.attitude.w, q[3], accuracy: 1e-12)
    }
}
