#if canImport(CoreML)
import CoreML
import Foundation

/// The metadata an exported model carries (reverse-DNS keys of `smartposer export`), checked on load.
public struct ModelMetadata: Equatable {
    public var layoutVersion: Int, window: Int, rateHz: Double, outputLag: Int, outputIndex: Int

    public init(_ model: MLModel) throws {
        let user = model.modelDescription.metadata[MLModelMetadataKey.creatorDefinedKey] as? [String: String] ?? [:]
        func value(_ key: String) throws -> String {
            guard let v = user[key] else { throw SmartPoserError.modelMismatch("metadata key \(key) missing: not a SmartPoser export") }
            return v
        }
        layoutVersion = Int(try value(Layout.metadataKeyLayoutVersion)) ?? -1
        window = Int(try value(Layout.metadataKeyWindow)) ?? -1
        rateHz = Double(try value(Layout.metadataKeyRate)) ?? -1
        outputLag = Int(try value(Layout.metadataKeyOutputLag)) ?? -1
        outputIndex = Int(try value(Layout.metadataKeyOutputIndex)) ?? -1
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

/// Runs an exported streaming model: SmartPoserStreaming (stateful, iOS 18+) or
/// SmartPoserStreamingStateless (iOS 16/17, the window travels in and out). Each call consumes the newest
/// frame of the window it is given; the model keeps its own rolling window, so the app must call it once
/// per frame, in order (SmartPoserSession does).
public final class CoreMLPoseModel: PoseModel {
    public let window = Layout.window
    public let outputIndex = Layout.outputIndex
    public let metadata: ModelMetadata
    private let model: MLModel
    private let stateful: Bool
    private var state: AnyObject?  // MLState on iOS 18+
    private var windowIn: MLMultiArray

    /// `url`: a compiled `.mlmodelc` (or an `.mlpackage`, compiled here).
    public init(url: URL, configuration: MLModelConfiguration = MLModelConfiguration()) throws {
        let compiled = url.pathExtension == "mlpackage" ? try MLModel.compileModel(at: url) : url
        configuration.computeUnits = .cpuOnly  // LSTMs run on the CPU (BNNS) in Core ML anyway
        model = try MLModel(contentsOf: compiled, configuration: configuration)
        metadata = try ModelMetadata(model)
        try metadata.check()
        windowIn = try MLMultiArray(shape: [1, NSNumber(value: Layout.window), NSNumber(value: Layout.nFeatures)], dataType: .float32)
        for i in 0..<windowIn.count { windowIn[i] = 0 }  // zeros: the first frame fills the window
        if #available(iOS 18.0, macOS 15.0, watchOS 11.0, *), !model.modelDescription.stateDescriptionsByName.isEmpty {
            stateful = true
            state = model.makeState()
        } else {
            stateful = false
        }
    }

    public func predict(window w: ArraySlice<Double>) throws -> (joints: [Double], distance: Double) {
        let n = Layout.nFeatures
        let frame = try MLMultiArray(shape: [1, NSNumber(value: n)], dataType: .float32)
        let newest = w.index(w.endIndex, offsetBy: -n)
        for k in 0..<n { frame[k] = NSNumber(value: w[newest + k]) }
        var inputs: [String: MLFeatureValue] = ["frame": MLFeatureValue(multiArray: frame)]
        if !stateful { inputs["window_in"] = MLFeatureValue(multiArray: windowIn) }
        let provider = try MLDictionaryFeatureProvider(dictionary: inputs)
        let out: MLFeatureProvider
        if #available(iOS 18.0, macOS 15.0, watchOS 11.0, *), stateful, let s = state as? MLState {
            out = try model.prediction(from: provider, using: s)
        } else {
            out = try model.prediction(from: provider)
            if let next = out.featureValue(for: "window_out")?.multiArrayValue { windowIn = next }
        }
        guard let j = out.featureValue(for: "joints")?.multiArrayValue, let d = out.featureValue(for: "distance")?.multiArrayValue else {
            throw SmartPoserError.modelMismatch("model has no 'joints' / 'distance' outputs")
        }
        return ((0..<Layout.nOutputs).map { j[$0].doubleValue }, d[0].doubleValue)
    }
}
#endif
