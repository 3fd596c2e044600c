import Foundation

/// The weights bundle as JSON (`smartposer fixtures` writes it
/// from the same arrays as runtime_ref's weights.npz; torch's parameter names). JSON keys are snake_case,
/// mapped by `CodingKeys`.
public struct WeightsBundle: Decodable, Sendable {
    /// The architecture and layout the weights were trained for.
    public struct Config: Decodable, Equatable, Sendable {
        public var nFeatures: Int, correctorHidden: Int, correctorLayers: Int, poseHidden: Int, poseLayers: Int
        public var nOutputs: Int, window: Int, outputIndex: Int, layoutVersion: Int
        /// 1 (or absent, as in bundles from before bone projection): joints are projected onto the bone lengths.
        public var projectBones: Int?

        enum CodingKeys: String, CodingKey {
            case nFeatures = "n_features", correctorHidden = "corrector_hidden", correctorLayers = "corrector_layers"
            case poseHidden = "pose_hidden", poseLayers = "pose_layers", nOutputs = "n_outputs", window
            case outputIndex = "output_index", layoutVersion = "layout_version", projectBones = "project_bones"
        }
    }

    /// One tensor: its shape and its values, row-major.
    public struct Tensor: Decodable, Sendable {
        public var shape: [Int]
        public var data: [Double]
    }

    public var format: String
    public var formatVersion: Int
    public var config: Config
    /// SHA-256 of the checkpoint the weights came from.
    public var sourceSha256: String
    public var arrays: [String: Tensor]

    enum CodingKeys: String, CodingKey {
        case format, formatVersion = "format_version", config, sourceSha256 = "source_sha256", arrays
    }

    /// Read and check a `weights.json` file.
    public static func load(_ url: URL) throws -> WeightsBundle {
        let data: Data
        do { data = try Data(contentsOf: url) } catch { throw SmartPoserError.weights("\(url.path): cannot read (\(error.localizedDescription))") }
        return try decode(data, source: url.path)
    }

    /// Decode and check weights JSON; `source` names it in errors.
    public static func decode(_ data: Data, source: String) throws -> WeightsBundle {
        let bundle: WeightsBundle
        do { bundle = try JSONDecoder().decode(WeightsBundle.self, from: data) } catch {
            throw SmartPoserError.weights("\(source): not a SmartPoser weights JSON (\(error))")
        }
        guard bundle.format == "smartposer-weights-json", bundle.formatVersion == 1 else {
            throw SmartPoserError.weights("\(source): format \(bundle.format) v\(bundle.formatVersion), expected smartposer-weights-json v1")
        }
        let c = bundle.config
        guard c.layoutVersion == Layout.version, c.window == Layout.window, c.outputIndex == Layout.outputIndex,
              c.nFeatures == Layout.nFeatures else {
            throw SmartPoserError.modelMismatch("\(source): layout v\(c.layoutVersion), window \(c.window), "
                + "output index \(c.outputIndex); this package uses v\(Layout.version), \(Layout.window), \(Layout.outputIndex)")
        }
        return bundle
    }

    func tensor(_ name: String, _ shape: [Int]) throws -> [Double] {
        guard let a = arrays[name] else { throw SmartPoserError.weights("missing weight \(name)") }
        guard a.shape == shape, a.data.count == shape.reduce(1, *) else {
            throw SmartPoserError.weights("weight \(name): shape \(a.shape), expected \(shape)")
        }
        return a.data
    }
}
