// Linux stand-in for the part of Core ML that CoreMLPoseModel and CompiledModelCache use. Compiled only
// where `import CoreML` is impossible, so an app on an Apple platform never sees it: there these names are
// Apple's. Signatures transcribed from developer.apple.com/documentation/coreml (each declaration quotes the
// signature it stands in for); behaviour is supplied by tests (`MLModel.standInLoader`,
// `MLModel(standIn:configuration:)`), never by real inference.
#if !canImport(CoreML)
import Foundation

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
            throw StandInError.invalidArgument("MLMultiArray.shape \(dims) is not a valid shape")
        }
        self.shape = shape
        strides = dims.indices.map { k in NSNumber(value: dims[(k + 1)...].reduce(1, *)) }  // row-major (C order)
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
#endif
