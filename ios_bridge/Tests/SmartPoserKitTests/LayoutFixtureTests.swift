import Foundation
import XCTest

@testable import SmartPoserKit

/// Every `Layout` constant (and the bone-length range) equal to runtime_ref's: `layout.json`, written by
/// `smartposer fixtures DIR` from `runtime_ref.layout.layout_metadata()` and the
/// constants behind it. A constant changed on one side only fails here.
final class LayoutFixtureTests: XCTestCase {
    struct LayoutFixture: Decodable {
        struct Constants: Decodable {
            var layoutVersion, window, outputLag, outputIndex, nFeatures, nJoints, nOutputs: Int
            var rateHz, accScale, rotationTolerance, quaternionNormTolerance, maxFeatureAbs, gravityMS2: Double
            var upperArmPerSpan, forearmPerSpan, boneEps: Double
            var armSpanRangeM, boneRangeM: [Double]
            var joints, featureNames: [String]
            var slices: [String: [Int]]

            enum CodingKeys: String, CodingKey {
                case layoutVersion = "layout_version", window, outputLag = "output_lag", outputIndex = "output_index"
                case nFeatures = "n_features", nJoints = "n_joints", nOutputs = "n_outputs", rateHz = "rate_hz", accScale = "acc_scale"
                case rotationTolerance = "rotation_tolerance", quaternionNormTolerance = "quaternion_norm_tolerance"
                case maxFeatureAbs = "max_feature_abs", gravityMS2 = "gravity_m_s2", upperArmPerSpan = "upper_arm_per_span"
                case forearmPerSpan = "forearm_per_span", boneEps = "bone_eps", armSpanRangeM = "arm_span_range_m"
                case boneRangeM = "bone_range_m", joints, featureNames = "feature_names", slices
            }
        }

        var metadata: [String: String]
        var metadataPrefix: String
        var constants: Constants

        enum CodingKeys: String, CodingKey { case metadata, metadataPrefix = "metadata_prefix", constants }
    }

    func fixture() throws -> LayoutFixture {
        let url = GoldenFixtureTests.dir.appendingPathComponent("layout.json")
        guard FileManager.default.fileExists(atPath: url.path) else {
            XCTFail("missing fixture \(url.path): run `smartposer fixtures \(GoldenFixtureTests.dir.path)` first")
            throw SmartPoserError.fixture("missing layout.json")
        }
        return try JSONDecoder().decode(LayoutFixture.self, from: try Data(contentsOf: url))
    }

    func testEveryConstantIsRuntimeRefs() throws {
        let c = try fixture().constants
        XCTAssertEqual(Layout.version, c.layoutVersion)
        XCTAssertEqual(Layout.window, c.window)
        XCTAssertEqual(Layout.rateHz, c.rateHz)
        XCTAssertEqual(Layout.outputLag, c.outputLag)
        XCTAssertEqual(Layout.outputIndex, c.outputIndex)
        XCTAssertEqual(Layout.accScale, c.accScale)
        XCTAssertEqual([Layout.armSpanRange.lowerBound, Layout.armSpanRange.upperBound], c.armSpanRangeM)
        XCTAssertEqual(Layout.rotationTolerance, c.rotationTolerance)
        XCTAssertEqual(Layout.quaternionNormTolerance, c.quaternionNormTolerance)
        XCTAssertEqual(Layout.maxFeatureAbs, c.maxFeatureAbs)
        XCTAssertEqual(Layout.gravity, c.gravityMS2)
        XCTAssertEqual(Layout.nFeatures, c.nFeatures)
        XCTAssertEqual(Layout.nJoints, c.nJoints)
        XCTAssertEqual(Layout.nOutputs, c.nOutputs)
        XCTAssertEqual(Layout.upperArmPerSpan, c.upperArmPerSpan)
        XCTAssertEqual(Layout.forearmPerSpan, c.forearmPerSpan)
        XCTAssertEqual(Layout.boneEps, c.boneEps)
        XCTAssertEqual([Layout.boneLengthRange.lowerBound, Layout.boneLengthRange.upperBound], c.boneRangeM)
        XCTAssertEqual(Layout.joints, c.joints)
        XCTAssertEqual(Layout.featureNames, c.featureNames)
        let slices = ["distance": Layout.distance, "phone_rot": Layout.phoneRot, "watch_rel_rot": Layout.watchRelRot,
                      "phone_acc": Layout.phoneAcc, "watch_rel_acc": Layout.watchRelAcc]
        XCTAssertEqual(slices.mapValues { [$0.lowerBound, $0.upperBound] }, c.slices)
    }

    func testMetadataIsLayoutMetadata() throws {
        let f = try fixture()
        XCTAssertEqual(Layout.metadataPrefix, f.metadataPrefix)
        // the keys a model is checked with (ModelMetadata) read back this package's own numbers
        let meta = try ModelMetadata(creatorDefined: f.metadata)
        XCTAssertNoThrow(try meta.check())
        XCTAssertEqual(meta.window, Layout.window)
        XCTAssertEqual(meta.outputIndex, Layout.outputIndex)
        XCTAssertEqual(f.metadata[Layout.metadataPrefix + "n_features"], "\(Layout.nFeatures)")
        XCTAssertEqual(f.metadata[Layout.metadataPrefix + "feature_names"], Layout.featureNames.joined(separator: ","))
        XCTAssertEqual(f.metadata[Layout.metadataPrefix + "joints"], Layout.joints.joined(separator: ","))
        XCTAssertEqual(f.metadata[Layout.metadataPrefix + "acc_scale"], "1/30")
        XCTAssertEqual(Layout.accScale, 1.0 / 30.0)
        for key in [Layout.metadataKeyLayoutVersion, Layout.metadataKeyWindow, Layout.metadataKeyRate,
                    Layout.metadataKeyOutputLag, Layout.metadataKeyOutputIndex] {
            XCTAssertNotNil(f.metadata[key], "\(key) is a key of layout_metadata()")
        }
    }
}
