import Foundation

/// The metadata an exported model carries (reverse-DNS `com.smartposer.*` keys of `smartposer export`),
/// checked on load: a model whose window, rate, lag or layout version differ is refused.
public struct ModelMetadata: Equatable, Sendable {
    public var layoutVersion: Int, window: Int, rateHz: Double, outputLag: Int, outputIndex: Int
    /// `com.smartposer.toolkit_version` (nil when absent): part of the compiled-model cache key.
    public var toolkitVersion: String?

    /// From the creator-defined (user) metadata dictionary of a Core ML model or an ONNX model's props.
    public init(creatorDefined user: [String: String]) throws {
        func value(_ key: String) throws -> String {
            guard let v = user[key] else { throw SmartPoserError.modelMismatch("metadata key \(key) missing: not a SmartPoser export") }
            return v
        }
        layoutVersion = Int(try value(Layout.metadataKeyLayoutVersion)) ?? -1
        window = Int(try value(Layout.metadataKeyWindow)) ?? -1
        rateHz = Double(try value(Layout.metadataKeyRate)) ?? -1
        outputLag = Int(try value(Layout.metadataKeyOutputLag)) ?? -1
        outputIndex = Int(try value(Layout.metadataKeyOutputIndex)) ?? -1
        toolkitVersion = user[Layout.metadataKeyToolkitVersion]
    }

    /// Refuse a model whose window, rate, lag or layout differs from this package's.
    public func check() throws {
        guard layoutVersion == Layout.version, window == Layout.window, rateHz == Layout.rateHz,
              outputLag == Layout.outputLag, outputIndex == Layout.outputIndex else {
            throw SmartPoserError.modelMismatch("model has layout v\(layoutVersion), window \(window), \(rateHz) Hz, lag \(outputLag); "
                + "this package expects v\(Layout.version), \(Layout.window), \(Layout.rateHz) Hz, lag \(Layout.outputLag)")
        }
    }
}
