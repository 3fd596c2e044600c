import Foundation
import XCTest

@testable import SmartPoserKit

/// Arms that are always arms: the projection puts the segments on the proportional lengths, and the decoder
/// puts them on a wearer's measured lengths, keeping the network's directions (runtime_ref/bones.py).
final class BoneLengthTests: XCTestCase {
    private func length(_ a: Vec3, _ b: Vec3) -> Double {
        let d = a - b
        return (d.x * d.x + d.y * d.y + d.z * d.z).squareRoot()
    }

    func testProjectionGivesTheProportionalLengthsAndKeepsDirections() {
        let raw = [0.001, -0.002, 0.0, 0.05, 0.02, -0.08, 0.09, 0.1, -0.1]  // a shrunken arm
        let p = BoneProjection.project(raw)
        let s = Vec3(p[0], p[1], p[2]), e = Vec3(p[3], p[4], p[5]), w = Vec3(p[6], p[7], p[8])
        XCTAssertEqual(length(e, s), Layout.upperArmPerSpan, accuracy: 1e-4)
        XCTAssertEqual(length(w, e), Layout.forearmPerSpan, accuracy: 1e-4)
        let u = Vec3(raw[3] - raw[0], raw[4] - raw[1], raw[5] - raw[2]), pu = e - s
        let cos = (u.x * pu.x + u.y * pu.y + u.z * pu.z) / (length(u, .zero) * length(pu, .zero))
        XCTAssertEqual(cos, 1, accuracy: 1e-12, "direction kept")
        XCTAssertTrue(BoneProjection.project([Double](repeating: 0, count: 9)).allSatisfy { $0.isFinite }, "zero-length segments stay finite")
    }

    func testDecoderPutsSegmentsOnTheWearersMeasuredLengths() throws {
        let joints = BoneProjection.project([0, 0, 0, 0.1, 0.05, -0.1, 0.2, 0.1, -0.05])
        let d = try PoseDecoder(armSpan: 1.7, upperArm: 0.33, forearm: 0.27)
        let pose = d.decode(joints: joints, distance: 0.3, frameIndex: 0, timestamp: 0, ready: true)
        XCTAssertEqual(length(pose.elbow, pose.shoulder), 0.33, accuracy: 1e-3)
        XCTAssertEqual(length(pose.wrist, pose.elbow), 0.27, accuracy: 1e-3)
        let byProportion = try PoseDecoder(armSpan: 1.7).decode(joints: joints, distance: 0.3, frameIndex: 0, timestamp: 0, ready: true)
        XCTAssertEqual(length(byProportion.elbow, byProportion.shoulder), Layout.upperArmPerSpan * 1.7, accuracy: 1e-3)
        XCTAssertThrowsError(try PoseDecoder(armSpan: 1.7, upperArm: 2.0))
        XCTAssertThrowsError(try PoseDecoder(armSpan: 1.7, forearm: .nan))
    }
}
