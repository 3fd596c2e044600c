// Linux stand-in for the part of Core ML that CoreMLPoseModel and CompiledModelCache use. Compiled only
// where `import CoreML` is impossible, so an app on an Apple platform never sees it: there these names are
// Apple's. Signatures transcribed from developer.apple.com/documentation/coreml (see the report in the
// commit that added this file); behaviour is supplied by tests (`MLModel.standInLoader`,
// `MLModel(standIn:configuration:)`), never by real inference.
#if !canImport(CoreML)
import Foundation

/// Stand-in of Core ML's `MLMultiArrayDataType`.
public enum MLMultiArrayDataType: Int {
    case float16 = 65552, float32 = 65568, float64 = 65600, int32 = 131104
    public static var double: MLMultiArrayDataType { .float64 }
    public static var float: MLMultiArrayDataType { .float32 }
}

/// Stand-in of `MLMultiArray`: row-major storage, `init(shape:dataType:)`, `shape`, `strides`, `count`,
/// `dataType`, `subscript(_: Int)` and `subscript(_: [NSNumber])`. float32 values are rounded to Float.
public final class MLMultiArray {
    public let shape: [NSNumber]
    public let strides: [NSNumber]
    public let dataType: MLMultiArrayDataType
    var storage: [Double]

    /// `init(shape: [NSNumber], dataType: MLMultiArrayDataType) throws`. (Apple leaves the contents
    /// uninitialised; the stand-in zeroes them.)
    public init(shape: [NSNumber], dataType: MLMultiArrayDataType) throws {
        let dims = shape.map { $0.intValue }
        guard !dims.isEmpty, dims.allSatisfy({ $0 > 0 }) else {
            throw SmartPoserError.invalidSample(field: "MLMultiArray.shape", index: nil, reason: "\(dims) is not a valid shape")
        }
        self.shape = shape
        strides = ExportIO.rowMajorStrides(dims).map { NSNumber(value: $0) }
        self.dataType = dataType
        storage = [Double](repeating: 0, count: dims.reduce(1, *))
    }

    /// `var count: Int { get }`
    public var count: Int { storage.count }

    private func stored(_ v: Double) -> Double { dataType == .float32 ? Double(Float(v)) : v }

    /// `subscript(idx: Int) -> NSNumber { get set }`: linear storage index.
    public subscript(index: Int) -> NSNumber {
        get { NSNumber(value: storage[index]) }
        set { storage[index] = stored(newValue.doubleValue) }
    }

    /// `subscript(key: [NSNumber]) -> NSNumber { get set }`: one index per dimension, through `strides`.
    public subscript(key: [NSNumber]) -> NSNumber {
        get { NSNumber(value: storage[offset(key)]) }
        set { storage[offset(key)] = stored(newValue.doubleValue) }
    }

    private func offset(_ key: [NSNumber]) -> Int {
        precondition(key.count == shape.count, "MLMultiArray stand-in: \(key.count) indices for \(shape.count) dimensions")
        return zip(key, strides).reduce(0) { $0 + $1.0.intValue * $1.1.intValue }
    }
}

/// Stand-in of `MLFeatureValue`: `init(multiArray:)` and `multiArrayValue`.
public final class MLFeatureValue {
    public let multiArrayValue: MLMultiArray?
    /// `convenience init(multiArray value: MLMultiArray)`
    public init(multiArray value: MLMultiArray) { multiArrayValue = value }
}

/// Stand-in of the `MLFeatureProvider` protocol.
public protocol MLFeatureProvider {
    /// `var featureNames: Set<String> { get }`
    var featureNames: Set<String> { get }
    /// `func featureValue(for featureName: String) -> MLFeatureValue?`
    func featureValue(for featureName: String) -> MLFeatureValue?
}

/// Stand-in of `MLDictionaryFeatureProvider`: `init(dictionary:)`, `dictionary`, `subscript(_:)`.
public final class MLDictionaryFeatureProvider: MLFeatureProvider {
    public let dictionary: [String: MLFeatureValue]

    /// `init(dictionary: [String : Any]) throws`: values must be `MLFeatureValue` or `MLMultiArray`.
    public init(dictionary: [String: Any]) throws {
        var d: [String: MLFeatureValue] = [:]
        for (k, v) in dictionary {
            if let f = v as? MLFeatureValue { d[k] = f } else if let a = v as? MLMultiArray { d[k] = MLFeatureValue(multiArray: a) } else {
                throw SmartPoserError.invalidSample(field: k, index: nil, reason: "not representable as an MLFeatureValue")
            }
        }
        self.dictionary = d
    }

    public var featureNames: Set<String> { Set(dictionary.keys) }
    public func featureValue(for featureName: String) -> MLFeatureValue? { dictionary[featureName] }
    /// `subscript(featureName: String) -> MLFeatureValue? { get }`
    public subscript(featureName: String) -> MLFeatureValue? { dictionary[featureName] }
}

/// Stand-in of `MLComputeUnits`.
public enum MLComputeUnits: Int {
    case cpuOnly = 0, cpuAndGPU = 1, all = 2, cpuAndNeuralEngine = 3
}

/// Stand-in of `MLModelConfiguration` (an NSObject with NSCopying, as Apple's): `computeUnits`.
public final class MLModelConfiguration: NSObject, NSCopying {
    /// `var computeUnits: MLComputeUnits { get set }` (Apple's default: `.all`).
    public var computeUnits: MLComputeUnits = .all

    public override init() { super.init() }

    public func copy(with zone: NSZone? = nil) -> Any {
        let c = MLModelConfiguration()
        c.computeUnits = computeUnits
        return c
    }
}

/// Stand-in of `MLModelMetadataKey` (`creatorDefinedKey`, `versionString`, `author`, `description`, `license`).
public struct MLModelMetadataKey: Hashable, RawRepresentable {
    public let rawValue: String
    public init(rawValue: String) { self.rawValue = rawValue }
    /// `static let creatorDefinedKey: MLModelMetadataKey`: the model's `[String: String]` user metadata.
    public static let creatorDefinedKey = MLModelMetadataKey(rawValue: "MLModelCreatorDefinedKey")
    public static let versionString = MLModelMetadataKey(rawValue: "MLModelVersionStringKey")
    public static let author = MLModelMetadataKey(rawValue: "MLModelAuthorKey")
    public static let description = MLModelMetadataKey(rawValue: "MLModelDescriptionKey")
    public static let license = MLModelMetadataKey(rawValue: "MLModelLicenseKey")
}

/// Stand-in of `MLMultiArrayConstraint`: `shape`, `dataType`.
public final class MLMultiArrayConstraint {
    public let shape: [NSNumber]
    public let dataType: MLMultiArrayDataType
    init(shape: [Int], dataType: MLMultiArrayDataType) {
        self.shape = shape.map { NSNumber(value: $0) }
        self.dataType = dataType
    }
}

/// Stand-in of `MLFeatureDescription`: `name`, `multiArrayConstraint`.
public final class MLFeatureDescription {
    public let name: String
    public let multiArrayConstraint: MLMultiArrayConstraint?
    init(name: String, shape: [Int]?, dataType: MLMultiArrayDataType = .float32) {
        self.name = name
        multiArrayConstraint = shape.map { MLMultiArrayConstraint(shape: $0, dataType: dataType) }
    }
}

/// Stand-in of `MLModelDescription`: `metadata`, `inputDescriptionsByName`, `outputDescriptionsByName`,
/// `stateDescriptionsByName`.
public final class MLModelDescription {
    /// `var metadata: [MLModelMetadataKey : Any] { get }`
    public let metadata: [MLModelMetadataKey: Any]
    public let inputDescriptionsByName: [String: MLFeatureDescription]
    public let outputDescriptionsByName: [String: MLFeatureDescription]
    /// `var stateDescriptionsByName: [String : MLFeatureDescription] { get }` (iOS 18+ in Core ML).
    public let stateDescriptionsByName: [String: MLFeatureDescription]

    init(creatorDefined: [String: String], inputs: [String: [Int]], outputs: [String: [Int]], states: [String: [Int]] = [:]) {
        metadata = [.creatorDefinedKey: creatorDefined]
        func describe(_ d: [String: [Int]], _ t: MLMultiArrayDataType) -> [String: MLFeatureDescription] {
            Dictionary(uniqueKeysWithValues: d.map { ($0.key, MLFeatureDescription(name: $0.key, shape: $0.value, dataType: t)) })
        }
        inputDescriptionsByName = describe(inputs, .float32)
        outputDescriptionsByName = describe(outputs, .float32)
        stateDescriptionsByName = describe(states, .float16)
    }
}

/// Stand-in of `MLState` (iOS 18+): an opaque handle to the model's state buffers.
public final class MLState {
    var buffers: [String: MLMultiArray]
    init(buffers: [String: MLMultiArray]) { self.buffers = buffers }
}

/// What a stand-in model does: its description and its prediction (tests supply it).
struct MLStandInBehavior {
    var description: MLModelDescription
    var predict: (MLFeatureProvider, MLState?) throws -> MLFeatureProvider
}

/// Stand-in of `MLModel`: `init(contentsOf:configuration:)`, `modelDescription`, `configuration`,
/// `prediction(from:)`, `prediction(from:using:)`, `makeState()`, `compileModel(at:)`.
public final class MLModel {
    public let modelDescription: MLModelDescription
    /// `var configuration: MLModelConfiguration { get }`
    public let configuration: MLModelConfiguration
    let behavior: MLStandInBehavior

    /// How `init(contentsOf:configuration:)` makes a model on this platform (tests set it; nil = unavailable).
    static var standInLoader: ((URL, MLModelConfiguration) throws -> MLStandInBehavior)?

    init(standIn behavior: MLStandInBehavior, configuration: MLModelConfiguration = MLModelConfiguration()) {
        self.behavior = behavior
        modelDescription = behavior.description
        self.configuration = configuration
    }

    /// `convenience init(contentsOf url: URL, configuration: MLModelConfiguration) throws`
    public convenience init(contentsOf url: URL, configuration: MLModelConfiguration) throws {
        guard let load = MLModel.standInLoader else {
            throw SmartPoserError.platformUnavailable("Core ML: cannot load \(url.lastPathComponent)")
        }
        self.init(standIn: try load(url, configuration), configuration: configuration)
    }

    /// `func prediction(from input: any MLFeatureProvider) throws -> any MLFeatureProvider`
    public func prediction(from input: MLFeatureProvider) throws -> MLFeatureProvider { try behavior.predict(input, nil) }

    /// `func prediction(from inputFeatures: any MLFeatureProvider, using state: MLState) throws -> any MLFeatureProvider`
    public func prediction(from inputFeatures: MLFeatureProvider, using state: MLState) throws -> MLFeatureProvider {
        try behavior.predict(inputFeatures, state)
    }

    /// `func makeState() -> MLState`: zero-filled buffers of `stateDescriptionsByName`.
    public func makeState() -> MLState {
        var buffers: [String: MLMultiArray] = [:]
        for (name, d) in modelDescription.stateDescriptionsByName {
            if let c = d.multiArrayConstraint, let a = try? MLMultiArray(shape: c.shape, dataType: c.dataType) { buffers[name] = a }
        }
        return MLState(buffers: buffers)
    }

    /// `class func compileModel(at modelURL: URL) throws -> URL`: not possible off Apple platforms.
    public class func compileModel(at modelURL: URL) throws -> URL {
        throw SmartPoserError.platformUnavailable("Core ML: cannot compile \(modelURL.lastPathComponent)")
    }
}
#endif
