import Foundation
import XCTest

@testable import SmartPoserKit

/// The watch-link wire format: round trip, and every malformed message is a package error, never a trap.
final class WatchSampleCodecTests: XCTestCase {
    func samples(_ n: Int) -> [WatchSample] {
        (0..<n).map { k in
            let a = Double(k) * 0.1
            return WatchSample(timestamp: 1000 + Double(k) * 0.04, attitude: Quaternion(x: sin(a) * 0.5, y: -0.25, z: 1e-300, w: cos(a)),
                               userAccelerationG: Vec3(-0.0, Double(k) / 3, -1e5))
        }
    }

    func expectError(_ data: Data, _ fragment: String, file: StaticString = #filePath, line: UInt = #line) {
        XCTAssertThrowsError(try WatchSampleCodec.decode(data), file: file, line: line) { e in
            guard case let SmartPoserError.watchLink(why) = e else { return XCTFail("\(e)", file: file, line: line) }
            XCTAssertTrue(why.contains(fragment), "\(why) should mention \(fragment)", file: file, line: line)
        }
    }

    func testRoundTripIsExact() throws {
        for n in [1, 5, WatchSampleCodec.maxSamples] {
            let s = samples(n)
            let data = try WatchSampleCodec.encode(s)
            XCTAssertEqual(data.count, 6 + 64 * n)
            XCTAssertEqual(try WatchSampleCodec.decode(data), s)
        }
    }

    func testLayoutIsMagicVersionLittleEndianCountAndDoubles() throws {
        let s = WatchSample(timestamp: 1.0, attitude: Quaternion(x: 0, y: 0, z: 0, w: 1), userAccelerationG: Vec3(0, 0, -2))
        let b = [UInt8](try WatchSampleCodec.encode([s, s, s]))
        XCTAssertEqual(Array(b[0..<6]), [0x53, 0x50, 0x57, 1, 3, 0])
        XCTAssertEqual(Array(b[6..<14]), [0, 0, 0, 0, 0, 0, 0xf0, 0x3f], "timestamp 1.0, binary64 little-endian")
        XCTAssertEqual(Array(b[(6 + 32)..<(6 + 40)]), [0, 0, 0, 0, 0, 0, 0xf0, 0x3f], "w = 1.0 is the 5th value")
        XCTAssertEqual(Array(b[(6 + 56)..<(6 + 64)]), [0, 0, 0, 0, 0, 0, 0, 0xc0], "acc z = -2.0 is the 8th value")
    }

    func testEncodeRefusesEmptyAndOversizedBatches() {
        XCTAssertThrowsError(try WatchSampleCodec.encode([]))
        XCTAssertThrowsError(try WatchSampleCodec.encode(samples(WatchSampleCodec.maxSamples + 1)))
    }

    func testTruncationAtEveryByteIsRefused() throws {
        let data = try WatchSampleCodec.encode(samples(5))
        for n in 0..<data.count {
            XCTAssertThrowsError(try WatchSampleCodec.decode(data.prefix(n)), "prefix of \(n) bytes") { e in
                guard case SmartPoserError.watchLink = e else { return XCTFail("\(n): \(e)") }
            }
        }
        expectError(data.prefix(100), "truncated")
        expectError(data.prefix(3), "shorter than")
        // a slice that does not start at index 0 decodes like a copy
        let padded = Data([0xff]) + data
        XCTAssertEqual(try WatchSampleCodec.decode(padded.dropFirst()), samples(5))
    }

    func testWrongMagicVersionCountAndTrailingBytesAreRefused() throws {
        var data = try WatchSampleCodec.encode(samples(2))
        var bad = data
        bad[0] = 0x58
        expectError(bad, "magic")
        bad = data
        bad[3] = 2
        expectError(bad, "version 2")
        expectError(data + Data([0]), "oversized")
        data[4] = 0
        data[5] = 0
        expectError(data, "count 0")
    }

    func testHugeCountsAndHugeMessagesAreRefusedWithoutReadingThem() throws {
        var header = Data([0x53, 0x50, 0x57, 1, 0xff, 0xff])
        expectError(header, "count 65535")
        header[4] = 65  // one above the limit, with data to match
        expectError(header + Data(count: 65 * 64), "count 65")
        var big = try WatchSampleCodec.encode(samples(1))
        big += Data(count: 8 << 20)  // 8 MiB of trailing garbage
        expectError(big, "oversized")
    }
}
