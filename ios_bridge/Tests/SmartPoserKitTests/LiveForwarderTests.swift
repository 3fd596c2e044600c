import Foundation
import XCTest

@testable import SmartPoserKit

/// LiveForwarder writes exactly the JSON lines of live/wire.py (`smartposer serve`).
final class LiveForwarderTests: XCTestCase {
    func testLinesMatchTheReceiversWireFormat() throws {
        var lines: [String] = []
        let f = try LiveForwarder(armSpan: 1.72, token: "a\"b\\c") { lines.append(String(decoding: $0, as: UTF8.self)) }
        let phone = PhoneSample(timestamp: 12.345, attitude: Quaternion(x: 0.1, y: -0.2, z: 0.3, w: 0.9273618495495703),
                                userAccelerationG: Vec3(0.01, -0.02, 1e-05))
        try f.forward(phone: phone, phase: .still)
        try f.forward(watch: WatchSample(timestamp: 12.351, attitude: phone.attitude, userAccelerationG: .zero), phase: .tpose)
        try f.forward(uwb: UWBSample(timestamp: 12.3, distance: 0.62))
        try f.forward(uwb: UWBSample(timestamp: 12.5, distance: nil), phase: .idle)
        XCTAssertEqual(lines.count, 5)
        XCTAssertEqual(lines[0], "{\"type\":\"hello\",\"arm_span\":1.72,\"token\":\"a\\\"b\\\\c\"}\n", "hello once, first, token escaped")
        XCTAssertEqual(lines[3], "{\"type\":\"uwb\",\"t\":12.3,\"d\":0.62,\"phase\":\"live\"}\n")
        for l in lines {
            XCTAssertTrue(l.hasSuffix("\n") && !l.dropLast().contains("\n"), "one object per line")
            XCTAssertLessThanOrEqual(l.utf8.count, LiveForwarder.maxLineBytes)
        }
        let objs = try lines.map { try XCTUnwrap(JSONSerialization.jsonObject(with: Data($0.utf8)) as? [String: Any]) }
        XCTAssertEqual(Set(objs[1].keys), ["type", "t", "q", "a", "phase"])
        XCTAssertEqual(objs[1]["type"] as? String, "phone")
        XCTAssertEqual(objs[1]["t"] as? Double, 12.345)
        XCTAssertTrue(lines[1].contains("\"q\":[0.1,-0.2,0.3,0.9273618495495703]"), "q: x, y, z, w, shortest round-trip digits")
        for (got, want) in zip(objs[1]["q"] as! [Double], [0.1, -0.2, 0.3, 0.9273618495495703]) {
            XCTAssertEqual(got, want, accuracy: 1e-15)  // Linux JSONSerialization's parser is not correctly rounded
        }
        XCTAssertEqual(objs[1]["a"] as? [Double], [0.01, -0.02, 1e-05], "a: user acceleration in g")
        XCTAssertEqual(objs[1]["phase"] as? String, "still")
        XCTAssertEqual(objs[2]["type"] as? String, "watch")
        XCTAssertEqual(objs[2]["phase"] as? String, "tpose")
        XCTAssertEqual(Set(objs[4].keys), ["type", "t", "d", "phase"])
        XCTAssertTrue(objs[4]["d"] is NSNull, "no reading: d is null")
    }

    func testNonFiniteValuesAreRefusedAndNothingIsWritten() throws {
        var lines: [Data] = []
        let f = try LiveForwarder(armSpan: 1.7) { lines.append($0) }
        XCTAssertThrowsError(try f.forward(phone: PhoneSample(timestamp: .nan, attitude: Quaternion(x: 0, y: 0, z: 0, w: 1), userAccelerationG: .zero)))
        XCTAssertThrowsError(try f.forward(uwb: UWBSample(timestamp: 1, distance: .infinity)))
        XCTAssertTrue(lines.isEmpty)
        XCTAssertThrowsError(try LiveForwarder(armSpan: 0.2) { _ in })
    }
}
