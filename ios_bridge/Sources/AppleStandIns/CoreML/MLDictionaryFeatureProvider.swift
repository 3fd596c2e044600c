// Linux stand-in for the part of Core ML that CoreMLPoseModel and CompiledModelCache use. Compiled only
// where `import CoreML` is impossible, so an app on an Apple platform never sees it: there these names are
// Apple's. Signatures transcribed from developer.apple.com/documentation/coreml (each declaration quotes the
// signature it stands in for); behaviour is supplied by tests (`MLModel.standInLoader`,
// `MLModel(standIn:configuration:)`), never by real inference.
#if !canImport(CoreML)
import Foundation

/// Stand-in of `MLDictionaryFeatureProvider`: `init(dictionary:)`, `dictionary`, `subscript(_:)`.
public final class MLDictionaryFeatureProvider: MLFeatureProvider {
    public let dictionary: [String: MLFeatureValue]

    /// `init(dictionary: [String : Any]) throws`: values must be `MLFeatureValue` or `MLMultiArray`.
    public init(dictionary: [String: Any]) throws {
        var d: [String: MLFeatureValue] = [:]
        for (k, v) in dictionary {
            if let f = v as? MLFeatureValue { d[k] = f } else if let a = v as? MLMultiArray { d[k] = MLFeatureValue(multiArray: a) } else {
                throw StandInError.invalidArgument("\(k): not representable as an MLFeatureValue")
            }
        }
        self.dictionary = d
    }

    public var featureNames: Set<String> { Set(dictionary.keys) }
    public func featureValue(for featureName: String) -> MLFeatureValue? { dictionary[featureName] }
    /// `subscript(featureName: String) -> MLFeatureValue? { get }`
    public subscript(featureName: String) -> MLFeatureValue? { dictionary[featureName] }
}
#endif
